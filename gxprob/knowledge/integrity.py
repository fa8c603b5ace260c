"""The row checks of ``kb.verify()`` beside its snapshot check: every stored row has the event that
wrote it and every event's row is there, each view's cloud has the digest its ``observe`` event
recorded, and every event's payload parses. Problems come back as sentences, never as exceptions.

Events written before the digest was recorded (``cloud_sha256`` in the ``observe`` payload) have
their views checked for presence only.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import sqlalchemy as sa

from gxprob.knowledge import schema

__all__ = [
    "ROW_EVENTS",
    "cloud_digest",
    "event_payloads",
    "open_problems",
    "row_problems",
    "snapshot_states",
]

ROW_EVENTS = {
    "observe": ("view_id", schema.views, "view"),
    "teach": ("demo_id", schema.demonstrations, "demonstration"),
    "trial": ("trial_id", schema.trials, "trial"),
}
"""Event kind -> (payload key of the row id, table, what a row is)."""


def cloud_digest(blob: bytes) -> str:
    """SHA-256 (hex) of a view's stored cloud bytes, as its ``observe`` event records it."""
    return hashlib.sha256(bytes(blob)).hexdigest()


def event_payloads(conn: sa.Connection) -> tuple[list[tuple[int, str, Any]], list[str]]:
    """Every event as ``(id, kind, payload)`` in id order, read as text and parsed here, and the
    events whose payload is not a JSON object."""
    e = schema.events
    rows = conn.execute(
        sa.select(e.c.id, e.c.kind, sa.cast(e.c.payload, sa.Text)).order_by(e.c.id)
    ).all()
    good, bad = [], []
    for event_id, kind, text in rows:
        try:
            payload = json.loads(text)
        except (TypeError, ValueError, RecursionError) as exc:
            bad.append(f"event {event_id} ({kind}): its payload is not JSON ({type(exc).__name__})")
            continue
        if not isinstance(payload, dict):
            bad.append(f"event {event_id} ({kind}): its payload is not a JSON object")
            continue
        good.append((int(event_id), str(kind), payload))
    return good, bad


def snapshot_states(conn: sa.Connection) -> tuple[dict[str, Any], list[str]]:
    """The stored snapshot states ``{key: state}``, read as text and parsed here, and the keys
    whose state does not parse."""
    t = schema.snapshots
    states, bad = {}, []
    for key, text in conn.execute(sa.select(t.c.key, sa.cast(t.c.state, sa.Text))).all():
        try:
            states[str(key)] = json.loads(text)
        except (TypeError, ValueError, RecursionError) as exc:
            bad.append(f"snapshot {key}: its state is not JSON ({type(exc).__name__})")
    return states, bad


def row_problems(conn: sa.Connection, events: list[tuple[int, str, Any]]) -> list[str]:
    """Rows without their event, events without their row, and view clouds whose digest differs
    from the one their event recorded."""
    problems = []
    for kind, (key, table, what) in ROW_EVENTS.items():
        named = {int(p[key]): p for _, k, p in events if k == kind and isinstance(p.get(key), int)}
        stored = {int(i) for (i,) in conn.execute(sa.select(table.c.id)).all()}
        problems += [f"{what} {i}: no {kind} event wrote it" for i in sorted(stored - set(named))]
        problems += [f"{what} {i}: its {kind} event names it, the row is missing"
                     for i in sorted(set(named) - stored)]  # fmt: skip
        if kind == "observe":
            v = schema.views
            for view_id, blob in conn.execute(sa.select(v.c.id, v.c.cloud)).all():
                want = named.get(int(view_id), {}).get("cloud_sha256")
                if want is not None and cloud_digest(blob) != want:
                    problems.append(
                        f"view {view_id}: its cloud differs from the digest its observe event "
                        "recorded (the stored bytes changed)"
                    )
    return problems


def open_problems(conn: sa.Connection) -> list[str]:
    """The cheap check at open, in a few aggregate queries: as many view, demonstration and trial
    rows as ``observe``, ``teach`` and ``trial`` events (nothing deletes them), and a snapshot head
    that names an event of the log with the digest it recorded. Empty when all agree."""
    from gxprob.knowledge import loading  # loading imports the models: only when opening

    e = schema.events
    # one pass of sums rather than a GROUP BY, which sorts the kinds (a third faster at 100k)
    sums = [sa.func.sum(sa.case((e.c.kind == kind, 1), else_=0)) for kind in ROW_EVENTS]
    kinds = dict(zip(ROW_EVENTS, conn.execute(sa.select(*sums)).one(), strict=True))
    problems = []
    for kind, (_, table, what) in ROW_EVENTS.items():
        rows = int(conn.execute(sa.select(sa.func.count()).select_from(table)).scalar() or 0)
        events = int(kinds[kind] or 0)  # NULL: no events at all
        if rows != events:
            problems.append(f"{rows} {what} rows but {events} {kind} events")
    head = loading.read_head(conn)
    if head is not None:
        at, digest = head
        row = conn.execute(sa.select(e.c.kind, e.c.payload).where(e.c.id == at)).first()
        if row is None:
            problems.append(f"the snapshots were taken after event {at}, which the log lacks")
        elif loading.event_digest(at, row.kind, row.payload) != digest:
            problems.append(f"event {at} differs from the one the snapshots were taken after")
    return problems
