"""The entry point of a process-pool worker of :mod:`gxprob.sim.campaign` (a spawned interpreter).

A worker's start and end cost CPU time that the campaign's local loop does not pay: an
interpreter, the imports of the simulator (0.5 - 0.8 s, scipy's 0.4 s among them, needed by every
scene through ``scipy.spatial.transform``) and the interpreter's teardown at exit (0.2 s: freeing
every module's objects one by one). This module is light (the standard library only), so that the
worker imports the simulator here, with the garbage collector paused (10 - 15 % of the imports'
CPU time goes to collections that free nothing); the imported objects are then frozen out of later
collections (:func:`gc.freeze`), and a worker whose campaign ended normally leaves with
:func:`os._exit` after flushing its streams and logging handlers, skipping the teardown. None of
this touches what a trial computes.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
from contextlib import suppress
from multiprocessing.connection import Connection

__all__ = ["main"]


def main(conn: Connection) -> None:  # pragma: no cover - runs in the child process
    """Run the campaign loop (``gxprob.sim.campaign._worker``) on ``conn``, then exit at once."""
    gc.disable()
    try:
        from gxprob.sim.campaign import _worker
    finally:
        gc.enable()
    gc.freeze()
    _worker(conn)  # an exception propagates: a traceback and a non-zero exit code, as before
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            with suppress(OSError, ValueError):  # closed or gone: nothing to flush
                stream.flush()
    os._exit(0)
