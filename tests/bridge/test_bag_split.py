"""The bridge's bag: split into complete files with metadata as it goes, a writer killed with
SIGKILL leaves a bag that opens, jaxwheel-bag-repair recovers the split in progress, and no
existing path is ever written over (in process, except the writer that is killed)."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from jaxwheel.bridge.bag import BagLogger, candidate_paths, fresh_path, write_json_atomic
from jaxwheel.io.rosbag import BagWriter
from jaxwheel.io.rosbag_split import SplitBagStorage, repair_bag


def tree(root: Path) -> dict[str, str]:
    """Every file under ``root`` -> sha256 (what a test compares before and after)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def read_counts(path) -> dict[str, int]:
    with Reader(path) as reader:
        n = sum(1 for _ in reader.messages())
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert n == reader.message_count == sum(counts.values())
        return counts


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_split_files_each_listed_as_it_finishes(tmp_path):
    clock = FakeClock()
    bag = BagWriter(tmp_path / "b", split_s=1.0, flush_s=0.25)
    bag.open()
    bag._writer.clock = clock  # (deterministic splits)
    assert read_counts(tmp_path / "b") == {}  # readable before the first message
    for k in range(25):  # 2.5 s of messages at 10 Hz, stamps out of order within a split
        clock.t = 0.1 * k
        bag.write_odom(0.1 * k + 0.05, (0.1 * k, 0.0, 0.0), (1.0, 0.0))
        bag.write_cmd_vel(0.1 * k, 1.0, 0.0)
        if k in (12, 22):  # a split has finished: the bag opens with everything in it
            counts = read_counts(tmp_path / "b")
            assert counts["/cmd_vel"] == (10 if k == 12 else 20)
    bag.close()
    assert read_counts(tmp_path / "b") == {"/odom": 25, "/tf": 25, "/cmd_vel": 25}
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [
        "b_0.mcap", "b_1.mcap", "b_2.mcap", "metadata.yaml"]


def test_split_bag_refuses_an_existing_path(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError):
        SplitBagStorage(tmp_path / "b")
    assert tree(tmp_path) == {"b/notes.txt": hashlib.sha256(b"mine").hexdigest()}


WRITER = textwrap.dedent("""
    import sys, time
    from jaxwheel.io.rosbag import BagWriter
    bag = BagWriter(sys.argv[1], split_s=float(sys.argv[2]), flush_s=0.05).open()
    n1, n2 = int(sys.argv[3]), int(sys.argv[4])
    for k in range(n1 + n2):
        if k == n1:
            bag.tick()
            bag._writer.split_s = 1e9  # the rest: one split, still in progress when killed
        bag.write_odom(0.01 * k, (0.01 * k, 0.0, 0.0), (1.0, 0.0))
        bag.write_cmd_vel(0.01 * k, 1.0, 0.0)
        if k % 20 == 19:
            time.sleep(0.06)
            bag.tick()  # (what the bag thread does when idle: flush)
    print("written", flush=True)
    time.sleep(60)
""")


def killed_writer(path: Path, split_s: float, n1: int, n2: int) -> None:
    """A writer process killed with SIGKILL after ``n1`` messages per topic in splits of
    ``split_s`` and ``n2`` more in a split it never finishes."""
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(split_s), str(n1),
                          str(n2)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "written"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)


def test_sigkilled_writer_leaves_a_readable_bag_and_repair_recovers_the_rest(tmp_path):
    bag = tmp_path / "b"
    killed_writer(bag, split_s=0.3, n1=200, n2=60)  # 200 in >= 0.6 s: splits finished
    before = read_counts(bag)  # opens as it was left
    staging = [p for p in bag.iterdir() if p.is_dir()]
    assert len(staging) == 1  # the split in progress
    left = tree(tmp_path)
    report = repair_bag(bag, log=lambda msg: None)
    after = read_counts(bag)
    assert after["/cmd_vel"] > before.get("/cmd_vel", 0)
    assert after["/cmd_vel"] == 260  # each 20 were flushed after a 60 ms pause
    assert set(report["recovered"]) == {f"{staging[0].name}.mcap"}
    now = tree(tmp_path)
    assert all(now[name] == digest for name, digest in left.items()
               if name != "b/metadata.yaml")  # nothing it found was changed
    assert now["b/metadata.before-repair.yaml"] == left["b/metadata.yaml"]


def test_repair_of_a_truncated_single_file_bag(tmp_path):
    bag = tmp_path / "old"
    with BagWriter(bag) as w:  # one file, as before splitting
        for k in range(50):
            w.write_cmd_vel(0.01 * k, 1.0, 0.0)
    mcap = bag / "old.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) - 200])  # the summary cut: what a kill left
    (bag / "metadata.yaml").unlink()
    repair_bag(bag, log=lambda msg: None)
    assert read_counts(bag) == {"/cmd_vel": 50}
    assert (bag / "old.recovered.mcap").exists() and mcap.stat().st_size == len(data) - 200


def test_repair_command_line(tmp_path):
    bag = tmp_path / "b"
    killed_writer(bag, split_s=30.0, n1=0, n2=60)  # nothing finished: the split in progress
    assert read_counts(bag) == {}
    exe = Path(sys.executable).with_name("jaxwheel-bag-repair")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "jaxwheel.io.rosbag_split"]
    res = subprocess.run([*cmd, str(bag)], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "opens with rosbags" in res.stdout
    assert read_counts(bag)["/cmd_vel"] == 60


def test_fresh_paths_never_existing(tmp_path):
    assert list(zip(range(3), candidate_paths("a/run1_stats.json"), strict=False)) == [
        (0, "a/run1_stats.json"), (1, "a/run1_stats_1.json"), (2, "a/run1_stats_2.json")]
    assert next(iter(candidate_paths("bags/run_bag/"))) == "bags/run_bag/"
    assert list(zip(range(2), candidate_paths("bags/run_bag"), strict=False)) == [
        (0, "bags/run_bag"), (1, "bags/run_bag_1")]
    (tmp_path / "run").mkdir()
    (tmp_path / "run_1").write_text("x")
    assert fresh_path(str(tmp_path / "run")) == str(tmp_path / "run_2")
    assert fresh_path(str(tmp_path / "new")) == str(tmp_path / "new")


def test_bag_logger_writes_nothing_before_open(tmp_path):
    logger = BagLogger(str(tmp_path / "b"), split_s=1.0, flush_s=0.1)
    logger.put("write_cmd_vel", 0.0, 1.0, 0.0)
    logger.close()  # start-up failed: nothing written
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "b").mkdir()
    logger = BagLogger(str(tmp_path / "b"), split_s=1.0, flush_s=0.1)
    logger.put("write_cmd_vel", 0.0, 1.0, 0.0)  # queued before open: written after it
    assert logger.open() == str(tmp_path / "b_1")
    logger.close()
    assert read_counts(tmp_path / "b_1") == {"/cmd_vel": 1}
    assert list((tmp_path / "b").iterdir()) == []


def test_stats_written_atomically(tmp_path):
    path = tmp_path / "s.json"
    write_json_atomic(str(path), {"a": 1})
    write_json_atomic(str(path), {"a": 2})
    assert path.read_text().replace(" ", "").replace("\n", "") == '{"a":2}'
    assert os.listdir(tmp_path) == ["s.json"]  # no temp file left
