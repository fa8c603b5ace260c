"""The persistent knowledge base: SQLAlchemy store, event log, in-memory models, packs.

The pack functions are imported on first use (they import PyYAML, which opening a knowledge base
does not need)."""

from gxprob._lazy import lazy_exports
from gxprob.knowledge.base import KnowledgeBase
from gxprob.knowledge.records import Demonstration, Event, ObjectRecord

_EXPORTS: dict[str, str] = {
    "available_packs": "gxprob.knowledge.packs",
    "load_pack": "gxprob.knowledge.packs",
    "read_pack": "gxprob.knowledge.packs",
}

__all__ = [
    "Demonstration",
    "Event",
    "KnowledgeBase",
    "ObjectRecord",
    "available_packs",
    "load_pack",
    "read_pack",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
