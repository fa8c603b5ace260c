"""The evaluation harness of both papers: object sets, jobs run in parallel and resumable, rates with
Wilson intervals, failure categories and figures (``gxprob evaluate``)."""

from gxprob.evaluation.jobs import CATEGORIES, DecompositionJob, PlannerJob
from gxprob.evaluation.objects import EvalObject, resolve
from gxprob.evaluation.report import Rate, Summary, summarise, wilson, write_report
from gxprob.evaluation.runner import KINDS, evaluate, read_rows

__all__ = [
    "CATEGORIES",
    "KINDS",
    "DecompositionJob",
    "EvalObject",
    "PlannerJob",
    "Rate",
    "Summary",
    "evaluate",
    "read_rows",
    "resolve",
    "summarise",
    "wilson",
    "write_report",
]
