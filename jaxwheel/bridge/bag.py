"""The bridge's logs: the rosbag2 (MCAP) bag, written from a queue on its own thread so that disk
never stalls the control loop, and the stats JSON. Topics: ``/odom`` + ``/tf``, ``/scan``,
``/cmd_vel``, ``/plan``, ``/local_plan`` (:class:`jaxwheel.io.rosbag.BagWriter`).

No log is ever written over: :func:`fresh_path` gives a run the configured name if nothing is
there, else the first free ``<name>_1``, ``<name>_2``, ... (``run1_stats.json`` ->
``run1_stats_1.json``). Nothing is created before :meth:`BagLogger.open`, which the bridge calls
once its start-up checks (ports, artifact) have passed; messages queued before that are written
then, or dropped if start-up fails. The bag is split into complete files of ``split_s`` seconds
with its metadata rewritten after each and the split in progress flushed every ``flush_s``
(:mod:`jaxwheel.io.rosbag_split`): a killed bridge leaves a bag that opens with rosbags, and
``jaxwheel-bag-repair`` recovers the split in progress up to its last flush. Stats are written
atomically (:func:`write_json_atomic`: temp file + rename).
"""

from __future__ import annotations

import itertools
import os
import queue
import threading
import time

from jaxwheel.bridge.diagnostics import log


def candidate_paths(path: str):
    """``path``, then ``<stem>_1<ext>``, ``<stem>_2<ext>``, ... (ext: a file's suffix; a bag
    directory has none)."""
    stem, ext = os.path.splitext(path.rstrip(os.sep))
    if ext and not ext[1:].isalpha():  # e.g. "run.2026" is a name, not a suffix
        stem, ext = stem + ext, ""
    yield path
    for n in itertools.count(1):
        yield f"{stem}_{n}{ext}"


def fresh_path(path: str) -> str:
    """The first of :func:`candidate_paths` that does not exist (a file or directory)."""
    return next(p for p in candidate_paths(path) if not os.path.lexists(p))


def write_json_atomic(path: str, obj: dict) -> None:
    """``obj`` as strict JSON at ``path`` (NaN -> null), durably: temp file, fsync, rename
    (the package's one writer, :func:`jaxwheel.io.records.write_json`)."""
    from jaxwheel.io.records import write_json

    write_json(path, obj, durable=True)


class BagLogger:
    """rosbag2 writes from a queue on their own thread (disk never stalls the control loop).
    Messages put before :meth:`open` wait in the queue (none is written before it)."""

    def __init__(self, path: str, thread_init=None, split_s: float = 30.0,
                 flush_s: float = 1.0) -> None:
        from rosbags.typesys import Stores, get_typestore

        import jaxwheel.io.rosbag  # noqa: F401 - imported (~0.25 s) and the message types built
        get_typestore(Stores.ROS2_HUMBLE)  # (~0.1 s, cached) now, off the path to the loop

        self.requested = path
        self.path = ""  # chosen by open()
        self.thread_init = thread_init
        self.split_s, self.flush_s = split_s, flush_s
        self.writer = None
        self.q: queue.Queue = queue.Queue(maxsize=10000)
        self.dropped = 0
        self._t: threading.Thread | None = None

    def open(self) -> str:
        """Create the bag under a fresh name (never an existing path) and start writing; returns
        the path."""
        from jaxwheel.io.rosbag import BagError, BagWriter

        offset = time.time_ns() - time.monotonic_ns()
        for path in candidate_paths(self.requested):
            if os.path.lexists(path):
                continue
            try:  # (the directory is created exclusively: a race with another run moves on)
                self.writer = BagWriter(path, time_offset_ns=offset, split_s=self.split_s,
                                        flush_s=self.flush_s).open()
            except BagError:
                continue
            self.path = path
            break
        self._t = threading.Thread(target=self._run, name="bag", daemon=True)
        self._t.start()
        return self.path

    def put(self, method: str, *args) -> None:
        try:
            self.q.put_nowait((method, args))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        if self.thread_init is not None:
            self.thread_init()  # lowest real-time priority: it blocks on disk without the GIL
        while True:
            try:
                item = self.q.get(timeout=self.flush_s)
            except queue.Empty:
                self._call("tick")  # finish or flush the split in progress
                continue
            if item is None:
                return
            self._call(item[0], *item[1])

    def _call(self, method: str, *args) -> None:
        try:
            getattr(self.writer, method)(*args)
        except Exception as exc:  # noqa: BLE001 - a logging failure must not stop the chair
            self.dropped += 1
            log(f"bag write {method} failed: {exc}")

    def close(self) -> None:
        """Write what is queued and close the bag (its metadata complete); before :meth:`open`
        (start-up failed) the queue is dropped and nothing was written."""
        if self._t is None:
            return
        self.q.put(None)
        self._t.join(timeout=10)
        self.writer.close()
