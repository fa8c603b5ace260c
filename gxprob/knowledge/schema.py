"""The relational schema of a knowledge base (SQLAlchemy Core), the same on SQLite and PostgreSQL.

The event log (``events``) is the source of truth and is append-only; the other tables are indexed
records of what the events created, and ``snapshots`` holds the models' posteriors as of the event
``event_id``, written in the same transaction as that event.
"""

from __future__ import annotations

import sqlalchemy as sa

__all__ = [
    "SCHEMA_VERSION",
    "TABLE_NAMES",
    "demonstrations",
    "events",
    "meta",
    "metadata",
    "objects",
    "snapshots",
    "tasks",
    "trials",
    "views",
]

#: Bumped whenever a table changes; ``gxprob.knowledge.store`` migrates or refuses older files.
SCHEMA_VERSION = 1

metadata = sa.MetaData()

meta = sa.Table(
    "gx_meta",
    metadata,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
)

objects = sa.Table(
    "gx_objects",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("name", sa.String(256), nullable=False, unique=True),
    sa.Column("created_at", sa.Float, nullable=False),
)

views = sa.Table(
    "gx_views",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("object_id", sa.Integer, sa.ForeignKey("gx_objects.id"), nullable=False, index=True),
    sa.Column("cloud", sa.LargeBinary, nullable=False),
    sa.Column("n_points", sa.Integer, nullable=False),
    sa.Column("frame", sa.JSON, nullable=False),
    sa.Column("attributes", sa.JSON, nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
)

tasks = sa.Table(
    "gx_tasks",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("name", sa.String(256), nullable=False, unique=True),
)

demonstrations = sa.Table(
    "gx_demonstrations",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("task_id", sa.Integer, sa.ForeignKey("gx_tasks.id"), nullable=False),
    sa.Column("object_id", sa.Integer, sa.ForeignKey("gx_objects.id"), nullable=False),
    sa.Column("afforded", sa.Boolean, nullable=False),
    sa.Column("fraction", sa.Float, nullable=True),
    sa.Column("length_ratio", sa.Float, nullable=True),
    sa.Column("pose", sa.JSON, nullable=True),
    sa.Column("source", sa.String(512), nullable=True, unique=True),
    sa.Column("superseded_by", sa.Integer, sa.ForeignKey("gx_demonstrations.id"), nullable=True),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Index("ix_gx_demonstrations_current", "task_id", "object_id", "superseded_by"),
)

trials = sa.Table(
    "gx_trials",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("object_id", sa.Integer, sa.ForeignKey("gx_objects.id"), nullable=True),
    sa.Column("task", sa.String(256), nullable=True),
    sa.Column("success", sa.Boolean, nullable=False),
    sa.Column("result", sa.JSON, nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
)

events = sa.Table(
    "gx_events",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("kind", sa.String(32), nullable=False),
    sa.Column("payload", sa.JSON, nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
)

snapshots = sa.Table(
    "gx_snapshots",
    metadata,
    sa.Column("key", sa.String(512), primary_key=True),
    sa.Column("event_id", sa.Integer, nullable=False),
    sa.Column("state", sa.JSON, nullable=False),
)

TABLE_NAMES = frozenset(metadata.tables)
