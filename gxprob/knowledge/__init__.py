"""The persistent knowledge base: SQLAlchemy store, event log, in-memory models, packs."""

from gxprob.knowledge.base import KnowledgeBase
from gxprob.knowledge.packs import available_packs, load_pack, read_pack
from gxprob.knowledge.records import Demonstration, Event, ObjectRecord

__all__ = [
    "Demonstration",
    "Event",
    "KnowledgeBase",
    "ObjectRecord",
    "available_packs",
    "load_pack",
    "read_pack",
]
