"""rosbag2 directories that survive a killed writer, and ``jaxwheel-bag-repair`` for the rest.

A bag written by :class:`SplitBagStorage` is one rosbag2 directory (MCAP storage) holding a
sequence of complete MCAP files ``<name>_0.mcap``, ``<name>_1.mcap``, ... (rosbag2's own naming
for split bags). Each file covers ``split_s`` seconds. While a split is being written it lives in
its own staging directory ``<name>/<name>_<k>/`` (rosbags' ``Writer`` writes one file per
directory); when it is complete (summary and footer written, fsynced) it moves up and
``metadata.yaml`` is rewritten (temp file + rename) listing every finished file. So at any instant
the directory opens with ``rosbags.rosbag2.Reader`` (and ``ros2 bag``, Foxglove): a process killed
with SIGKILL loses at most the split in progress.

Inside the split in progress the pending MCAP chunk is written out and fsynced every ``flush_s``
seconds (rosbags itself buffers up to 1 MiB, about 13 s of the bridge's topics, in memory), so the
staging file holds every message up to the last flush as complete chunk records.
:func:`repair_bag` (``jaxwheel-bag-repair BAG``) recovers those into a complete, indexed file
next to the others and rebuilds ``metadata.yaml`` from the files present; it also repairs a
single truncated ``.mcap`` (e.g. of the older single-file writer) into ``<file>.recovered.mcap``.
It never deletes or modifies a file it did not create: the truncated originals stay, and the
metadata it replaces is kept as ``metadata.before-repair[-N].yaml``.

rosbags has no equivalent (``rosbags-convert`` needs readable inputs; it can merge the split files
into one: ``rosbags-convert --src BAG --dst MERGED``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapReader
from ruamel.yaml import YAML

from jaxwheel.io.records import write_atomic

MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_DATA_END, OP_FOOTER = 0x0F, 0x02


def _yaml() -> YAML:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    return yaml


def empty_metadata(version: int = 8) -> dict[str, Any]:
    """rosbag2 metadata of a bag with no file yet (rosbags' Reader opens it: no messages)."""
    return {"version": version, "storage_identifier": "mcap", "relative_file_paths": [],
            "duration": {"nanoseconds": 0}, "starting_time": {"nanoseconds_since_epoch": 0},
            "message_count": 0, "topics_with_message_count": [], "compression_format": "",
            "compression_mode": "", "files": [], "custom_data": None, "ros_distro": "rosbags"}


def write_metadata(bag: Path, info: dict[str, Any]) -> None:
    """``metadata.yaml`` written as JSON (valid YAML, read by rosbags and ros2 bag alike): the
    bag thread rewrites it after every file, and ruamel took 0.9 s of GIL for 1000 files (an
    8 h run), JSON 10 ms."""
    write_atomic(bag / "metadata.yaml",
                 json.dumps({"rosbag2_bagfile_information": info}, indent=1) + "\n")


def merge_file(info: dict[str, Any], split: dict[str, Any], name: str) -> dict[str, Any]:
    """``info`` (the bag's metadata) with one more file ``name`` described by ``split`` (that
    file's own rosbag2 metadata, as rosbags' Writer wrote it)."""
    entry = dict(split["files"][0], path=name)
    start = entry["starting_time"]["nanoseconds_since_epoch"]
    end = start + entry["duration"]["nanoseconds"]
    if info["message_count"]:
        old_start = info["starting_time"]["nanoseconds_since_epoch"]
        end = max(end, old_start + info["duration"]["nanoseconds"])
        start = min(start, old_start)
    topics = {(t["topic_metadata"]["name"], t["topic_metadata"]["type"]): dict(t)
              for t in info["topics_with_message_count"]}
    for t in split["topics_with_message_count"]:
        key = (t["topic_metadata"]["name"], t["topic_metadata"]["type"])
        if key in topics:
            topics[key]["message_count"] += t["message_count"]
        else:
            topics[key] = dict(t)
    return {**info, "relative_file_paths": [*info["relative_file_paths"], name],
            "files": [*info["files"], entry], "message_count": info["message_count"]
            + entry["message_count"], "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": end - start},
            "topics_with_message_count": list(topics.values())}


class SplitBagStorage:
    """Messages (already CDR-serialised) into a rosbag2 directory of ``split_s``-second MCAP
    files, the split in progress flushed every ``flush_s`` (module docstring). ``path`` must not
    exist: it is created here (its parents too)."""

    def __init__(self, path: str | os.PathLike, *, split_s: float = 30.0, flush_s: float = 1.0,
                 version: int = 8, clock=time.monotonic) -> None:
        self.path = Path(path)
        self.split_s, self.flush_s = float(split_s), float(flush_s)
        self.version = version
        self.clock = clock
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.mkdir()  # FileExistsError: never write into (or over) an existing directory
        self.info = empty_metadata(version)
        write_metadata(self.path, self.info)
        self.files = 0  # finished splits
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._opened_at = self._flushed_at = 0.0
        self._unflushed = 0

    def _split_name(self) -> str:
        return f"{self.path.name}_{self.files}"

    def write(self, topic: str, msgtype: str, ns: int, data: bytes, typestore) -> None:
        if self._writer is None:
            self._writer = Writer(self.path / self._split_name(), version=self.version,
                                  storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
            self._connections = {}
            self._opened_at = self._flushed_at = self.clock()
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=typestore)
            self._connections[topic] = conn
        self._writer.write(conn, ns, data)
        self._unflushed += 1
        self.tick()

    def tick(self) -> None:
        """Finish the split once it is ``split_s`` old; else flush its chunk every ``flush_s``
        (the bag thread calls this when idle too)."""
        if self._writer is None:
            return
        now = self.clock()
        if now - self._opened_at >= self.split_s:
            self._finish_split()
        elif self._unflushed and now - self._flushed_at >= self.flush_s:
            self._flush(now)

    def _flush(self, now: float) -> None:
        storage = self._writer.storage
        # rosbags' MCAP storage keeps the pending chunk in memory: write it out as a complete
        # chunk record (what jaxwheel-bag-repair recovers after a kill)
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
        self._flushed_at = now
        self._unflushed = 0

    def _finish_split(self) -> None:
        writer, self._writer = self._writer, None
        writer.close()  # summary + footer, the split's own metadata.yaml
        name = self._split_name()
        staging = self.path / name
        split = _yaml().load((staging / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        final = self.path / f"{name}.mcap"
        with open(staging / f"{name}.mcap", "rb") as f:
            os.fsync(f.fileno())
        os.replace(staging / f"{name}.mcap", final)
        (staging / "metadata.yaml").unlink()  # (both written by this process, just now)
        staging.rmdir()
        self.info = merge_file(self.info, split, final.name)
        write_metadata(self.path, self.info)
        self.files += 1
        self._unflushed = 0

    def close(self) -> None:
        if self._writer is not None:
            self._finish_split()


# ------------------------------------------------------------------------------ repair

def complete_prefix(data: bytes) -> int:
    """The length of the complete records at the start of an MCAP file's bytes (magic, then
    records of opcode, u64 length, body); 0 if the magic is missing."""
    if not data.startswith(MCAP_MAGIC):
        return 0
    pos = end = len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        op, size = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        nxt = pos + 9 + size
        if nxt > len(data) or op in (OP_DATA_END, OP_FOOTER):
            break
        pos = end = nxt
    return end


def with_footer(prefix: bytes) -> bytes:
    """``prefix`` (complete records) closed as an MCAP without a summary: rosbags then scans it."""
    data_end = bytes([OP_DATA_END]) + struct.pack("<QI", 4, 0)
    footer = bytes([OP_FOOTER]) + struct.pack("<QQQI", 20, 0, 0, 0)
    return prefix + data_end + footer + MCAP_MAGIC


def opens(path: Path) -> bool:
    reader = McapReader(path)
    try:
        reader.open()
    except (ReaderError, OSError, AssertionError, ValueError, struct.error):
        return False
    reader.close()
    return True


def recover_file(src: Path, dst: Path) -> int:
    """The complete records of a truncated MCAP ``src`` rewritten as a complete, indexed file
    ``dst`` (must not exist); returns the number of messages recovered (0: nothing written)."""
    data = src.read_bytes()
    prefix = complete_prefix(data)
    if prefix <= len(MCAP_MAGIC):
        return 0
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with tempfile.TemporaryDirectory(dir=dst.parent, prefix=".repair-") as tmp:
        closed = Path(tmp) / "closed.mcap"
        closed.write_bytes(with_footer(data[:prefix]))
        reader = McapReader(closed)
        reader.open()
        messages = list(reader.messages_scan(reader.connections))
        reader.close()
        if not messages:
            return 0
        out = Path(tmp) / "out"
        writer = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns: dict[int, Any] = {}
        for conn, ns, raw in messages:
            if conn.id not in conns:
                conns[conn.id] = writer.add_connection(conn.topic, conn.msgtype, typestore=typestore)
            writer.write(conns[conn.id], ns, raw)
        writer.close()
        os.replace(out / "out.mcap", dst)
    return len(messages)


def _file_metadata(path: Path, version: int) -> dict[str, Any]:
    """rosbag2 metadata for one complete MCAP file (counts and times read from it)."""
    reader = McapReader(path)
    reader.open()
    try:
        meta = reader.metadata
        dump = dump_qos_v9 if version >= 9 else dump_qos_v8
        topics = [{"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                      "serialization_format": c.ext.serialization_format,
                                      "offered_qos_profiles": dump(c.ext.offered_qos_profiles),
                                      "type_description_hash": c.digest},
                   "message_count": c.msgcount} for c in reader.connections]
        start = meta.start_time if meta.message_count else 0
        duration = max(0, meta.duration - 1) if meta.message_count else 0
        return {"files": [{"path": path.name, "starting_time": {"nanoseconds_since_epoch": start},
                           "duration": {"nanoseconds": duration},
                           "message_count": meta.message_count}],
                "topics_with_message_count": topics}
    finally:
        reader.close()


def _keep_old_metadata(bag: Path) -> None:
    old = bag / "metadata.yaml"
    if not old.exists():
        return
    n, name = 0, "metadata.before-repair.yaml"
    while (bag / name).exists():
        n += 1
        name = f"metadata.before-repair-{n}.yaml"
    shutil.copy2(old, bag / name)


def repair_bag(bag: str | os.PathLike, log=print) -> dict[str, Any]:
    """Make what a killed writer left in ``bag`` readable (module docstring); returns
    {"files": [...listed...], "recovered": {file: messages}, "unreadable": [...]}."""
    bag = Path(bag)
    if not bag.is_dir():
        raise FileNotFoundError(f"{bag}: not a bag directory")
    recovered: dict[str, int] = {}
    unreadable: list[str] = []
    for staging in sorted(p for p in bag.iterdir() if p.is_dir() and not p.name.startswith(".")):
        src = staging / f"{staging.name}.mcap"
        dst = bag / src.name
        if src.exists() and not dst.exists():  # a split in progress when the writer died
            _recover_into(src, dst, recovered, unreadable, log)
    for src in sorted(bag.glob("*.mcap")):
        if src.name.endswith(".recovered.mcap") or opens(src):
            continue
        dst = src.with_name(src.name[:-len(".mcap")] + ".recovered.mcap")
        if not dst.exists():
            _recover_into(src, dst, recovered, unreadable, log)
        elif not opens(dst):
            unreadable.append(str(dst))
    files = _readable_files(bag)
    info = _rebuild_metadata(bag, files)
    _keep_old_metadata(bag)
    write_metadata(bag, info)
    log(f"{bag}: metadata.yaml lists {len(files)} file(s), {info['message_count']} messages")
    return {"files": [f.name for f in files], "recovered": recovered, "unreadable": unreadable}


def _recover_into(src: Path, dst: Path, recovered: dict, unreadable: list, log) -> None:
    if opens(src):
        shutil.copy2(src, dst)  # complete (killed before it moved): a copy, the original stays
        recovered[dst.name] = -1
        log(f"{src}: complete, copied to {dst.name}")
        return
    n = recover_file(src, dst)
    if n:
        recovered[dst.name] = n
        log(f"{src}: {n} messages recovered into {dst.name}")
    else:
        unreadable.append(str(src))
        log(f"{src}: no complete chunk to recover (the writer died before its first flush)")


def _readable_files(bag: Path) -> list[Path]:
    """The bag's complete top-level files (a truncated one is replaced by its recovery)."""
    files = []
    for f in sorted(bag.glob("*.mcap")):
        recovered = f.with_name(f.name[:-len(".mcap")] + ".recovered.mcap")
        if not f.name.endswith(".recovered.mcap") and recovered.exists():
            continue
        if opens(f):
            files.append(f)

    def order(f: Path):
        m = re.search(r"_(\d+)(?:\.recovered)?\.mcap$", f.name)
        return (int(m.group(1)) if m else -1, f.name)

    return sorted(files, key=order)


def _rebuild_metadata(bag: Path, files: list[Path]) -> dict[str, Any]:
    version = 8
    old = bag / "metadata.yaml"
    if old.exists():
        try:
            version = int(_yaml().load(old.read_text())["rosbag2_bagfile_information"]["version"])
        except Exception:  # noqa: BLE001 - a damaged old metadata file is rebuilt anyway
            version = 8
    info = empty_metadata(version)
    for f in files:
        info = merge_file(info, _file_metadata(f, version), f.name)
    return info


def repair_main(argv: list[str] | None = None) -> int:
    """``jaxwheel-bag-repair BAG [BAG ...]``: make bags left by a killed writer readable."""
    ap = argparse.ArgumentParser(prog="jaxwheel-bag-repair", description=(
        "Recover what a killed jaxwheel-bridge left in a rosbag2 (MCAP) directory: the split in "
        "progress is rewritten next to the others and metadata.yaml rebuilt. Deletes nothing."))
    ap.add_argument("bags", nargs="+", help="rosbag2 directories")
    args = ap.parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            report = repair_bag(bag)
        except (FileNotFoundError, PermissionError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            status = 2
            continue
        from rosbags.rosbag2 import Reader

        try:
            with Reader(bag) as reader:
                print(f"{bag}: opens with rosbags: {reader.message_count} messages, topics "
                      + ", ".join(f"{c.topic} {c.msgcount}" for c in reader.connections))
        except (ReaderError, OSError) as exc:
            print(f"error: {bag}: still not readable: {exc}", file=sys.stderr)
            status = 2
        if report["unreadable"]:
            print(f"{bag}: nothing recoverable in {report['unreadable']}")
    return status


if __name__ == "__main__":
    sys.exit(repair_main())
