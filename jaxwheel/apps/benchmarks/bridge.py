"""Hardware bridge timing against the chair simulator: control rate, jitter, start-up.

Each run exports the default controller for the rate (``jaxwheel-export``, its XLA cache warm),
starts ``jaxwheel-chair-sim`` on a pty (empty world, scans on loopback) and ``jaxwheel-bridge``
as two processes, and drives back and forth between two goals (a new goal is sent on the goal
socket at each arrival) for ``duration_s``. Figures are from the bridge's stats JSON:
achieved rate, period jitter |period - 1/rate| p50/p99, controller latency p50/p99, deadline
misses (ticks whose command was not written within their period: late, skipped or unsent; see
jaxwheel/bridge/timing.py), watchdog stops, and the slow cycles with their phase timings and
the hypervisor steal seen meanwhile. Start-up: from the bridge process's start (exec, Python +
JAX import included) to its first controller command, with the bridge's own breakdown, and the
same measured here from spawning the process. Targets (issue): 20 Hz with jitter p99 <= 2 ms
and 0 deadline misses; 50 Hz sustained; start-up <= 2 s.

Peer: while the bridge's loop runs, a bare loop at the same rate that does no work runs on a
thread here (:class:`_BareLoop`, same deadline bookkeeping): its misses and jitter are what the
machine alone costs a fixed-rate loop at that moment (on the 2-core development VM its vCPUs
stall for tens of ms several times a second, see docs/bridge.md "Timing"), printed beside the
bridge's as a ratio and kept as ``bare_loop_same_time``.

    python experiments/benchmarks/bridge.py                      # configs/bench/bridge.yaml
    python experiments/benchmarks/bridge.py rates.20.duration_s=60   # the full 60 s figure
"""

from __future__ import annotations

import json
import math
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from jaxwheel.config import CONFIG_DIR


class _Proc:
    def __init__(self, args: list[str]) -> None:
        self.p = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, bufsize=1,
                                  start_new_session=True)
        self.lines: queue.Queue = queue.Queue()
        self.err: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(x.rstrip()) for x in self.p.stdout],
                         daemon=True).start()
        threading.Thread(target=lambda: [self.err.append(x.rstrip()) for x in self.p.stderr],
                         daemon=True).start()

    def event(self, timeout: float) -> dict | None:
        try:
            line = self.lines.get(timeout=timeout)
        except queue.Empty:
            return None
        try:
            return json.loads(line)
        except json.JSONDecodeError:
            return {"event": "text", "line": line}

    def kill(self) -> None:
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGKILL)
        self.p.wait(timeout=10)


class _BareLoop:
    """The peer of each run: a loop at the same rate that does no work (its "command" is
    written the moment it wakes), on its own thread in this harness process at normal priority,
    running while the bridge runs. Its misses and jitter are what this machine alone costs a
    fixed-rate loop at the same moment (the VM's vCPUs stall for tens of ms at times; a
    SCHED_FIFO thread sleeping 1 ms measured wake-ups up to 60-80 ms on this 2-core VM), so the
    bridge's figures can be read against them. Same bookkeeping as the bridge (LoopTimer)."""

    def __init__(self, rate: float) -> None:
        from jaxwheel.bridge.timing import LoopTimer, StealClock

        self.period = 1.0 / rate
        self.timer = LoopTimer(self.period, time.monotonic() + self.period)
        self.steal = StealClock()
        self.steal_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bare-loop", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        steal0 = self.steal.read()
        while not self._stop.is_set():
            delay = self.timer.wait_time(time.monotonic())
            if delay > 0:
                time.sleep(delay)
            start = time.monotonic()
            self.timer.begin(start)
            self.timer.end(start, start)
        self.steal_s = self.steal.read() - steal0

    def stop(self) -> dict:
        self._stop.set()
        self._thread.join(timeout=5)
        self.steal.close()
        summary = self.timer.summary()
        summary.pop("slow_cycles")
        return {"ticks": summary["ticks"], "period_jitter_ms": summary["period_jitter_ms"],
                "start_lateness_ms": summary["start_lateness_ms"],
                "deadline_misses": summary["deadline_misses"],
                "deadline_miss_kinds": summary["deadline_miss_kinds"],
                "machine_steal_s": round(self.steal_s, 2)}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def export(out: Path, rate: float, cfg: DictConfig) -> float:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "jaxwheel.bridge.export", f"out_dir={out}",
                          f"control_rate_hz={rate}", *cfg.export_overrides],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"export failed: {res.stderr[-2000:]}")
    return time.perf_counter() - t0


def work_and_artifact(cfg: DictConfig, prefix: str) -> tuple[Path, Path]:
    """The work directory (``cfg.work_dir``, else a new temporary one) and the artifact
    (``cfg.artifact``, else ``<work>/artifact``, exported at ``cfg.rate_hz`` unless it is there)
    of a bridge experiment (experiments/bridge_ros2.py, bridge_localization.py)."""
    work = Path(cfg.work_dir) if cfg.work_dir else Path(tempfile.mkdtemp(prefix=prefix))
    work.mkdir(parents=True, exist_ok=True)
    artifact = Path(cfg.artifact) if cfg.artifact else work / "artifact"
    if not (artifact / "manifest.json").exists():
        export(artifact, cfg.rate_hz, OmegaConf.create({"export_overrides": []}))
    return work, artifact


def run_rate(rate: float, duration: float, artifact: Path, work: Path, cfg: DictConfig) -> dict:
    a, b = list(cfg.goal_a), list(cfg.goal_b)
    sim = _Proc([sys.executable, "-m", "jaxwheel.bridge.chair_sim",
                 f"start_pose=[{a[0]},{a[1]},{a[2]}]", *cfg.sim_overrides])
    bridge = None
    try:
        pty = sim.lines.get(timeout=120)
        ready = sim.event(60)
        goal_port = _free_udp_port()
        stats_path = work / f"stats_{rate:g}hz.json"
        # A reused work_dir: the bridge never writes over a stats file (it would write
        # stats_<rate>hz_1.json), and this run would read the previous run's.
        stats_path.unlink(missing_ok=True)
        spawn = time.monotonic()
        bridge = _Proc([sys.executable, "-m", "jaxwheel.bridge.runtime", f"port={pty}",
                        f"artifact={artifact}", f"control_rate_hz={rate}",
                        f"scan_port={ready['scan_port']}", "watchdog.scan_stale_s=1.0",
                        f"goal_port={goal_port}", f"initial_pose=[{a[0]},{a[1]},{a[2]}]",
                        f"goal=[{b[0]},{b[1]},{b[2]}]", f"max_run_s={duration}",
                        f"stats_path={stats_path}", *cfg.bridge_overrides])
        first_cmd_wall = None
        bare = None
        goals = [a, b]
        n_goal = 1
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        deadline = time.monotonic() + duration + cfg.startup_timeout_s + 30
        while bridge.p.poll() is None and time.monotonic() < deadline:
            ev = bridge.event(0.5)
            if ev is None:
                continue
            if ev.get("event") == "first_command" and first_cmd_wall is None:
                first_cmd_wall = time.monotonic() - spawn
                bare = _BareLoop(rate)  # (from here the bridge's loop runs at its rate)
            if ev.get("event") == "arrived":
                n_goal += 1
                sock.sendto(json.dumps({"goal": goals[n_goal % 2]}).encode(),
                            ("127.0.0.1", goal_port))
        bare_stats = bare.stop() if bare is not None else None
        bridge.p.wait(timeout=60)
        if not stats_path.exists():
            raise RuntimeError(f"bridge at {rate:g} Hz wrote no stats (exit {bridge.p.returncode}):"
                               "\n" + "\n".join(bridge.err[-30:]))
        stats = json.loads(stats_path.read_text())
        stats["spawn_to_first_command_s"] = first_cmd_wall
        stats["goals_sent"] = n_goal
        stats["bare_loop"] = bare_stats
        return stats
    finally:
        if bridge is not None:
            bridge.kill()
        sim.kill()


def run(cfg: DictConfig) -> dict:
    work = Path(cfg.work_dir) if cfg.work_dir else Path(tempfile.mkdtemp(prefix="bench_bridge_"))
    work.mkdir(parents=True, exist_ok=True)
    out: dict = {"rates": {}}
    for rate_key, rc in cfg.rates.items():
        rate = float(rate_key)
        artifact = work / f"artifact_{rate:g}hz"
        if cfg.reuse_artifacts and (artifact / "manifest.json").exists():
            export_s = None  # exported by an earlier run in this work_dir
        else:
            export_s = export(artifact, rate, cfg)
        load_before = os.getloadavg()
        st = run_rate(rate, float(rc.duration_s), artifact, work, cfg)
        jit, lat = st["period_jitter_ms"], st["controller_latency_ms"]
        period_ms = 1e3 / rate
        slow = st.get("slow_cycles", [])
        misses = [c for c in slow if c["missed"]]
        summary = {
            "duration_s": st["duration_s"], "achieved_rate_hz": st["achieved_rate_hz"],
            "period_jitter_ms": jit, "start_lateness_ms": st["start_lateness_ms"],
            "send_delay_ms": st["send_delay_ms"],
            "controller_latency_ms": lat, "deadline_misses": st["deadline_misses"],
            "deadline_miss_kinds": st["deadline_miss_kinds"],
            "ticks": st["ticks"], "commands_sent": st["commands_sent"],
            "stop_counts": st["stop_counts"], "arrivals": st["goals_sent"] - 1,
            "startup_to_first_command_s": st["startup_to_first_command_s"],
            "spawn_to_first_command_s": st["spawn_to_first_command_s"],
            "startup_events_s": st["startup_events_s"],
            "artifact_load_s": st["artifact_load_s"], "export_s": export_s,
            "slow_cycles_total": st["slow_cycles_total"],
            # Attribution of the late ticks (a tick can have several causes).
            "late_ticks_with_machine_steal": sum(c["machine_steal_ms"] > 0 for c in misses),
            "late_ticks_with_slow_controller": sum(
                (c["controller_ms"] or 0) > period_ms / 2 for c in misses),
            "late_ticks_with_late_wake_up": sum(c["wake_late_ms"] > period_ms / 2 for c in misses),
            "late_tick_records": misses[:20],
            "machine_steal_s_in_loop": st["machine_steal_s_in_loop"],
            "jax_compile_events_in_loop": st["jax_compile_events_in_loop"],
            "gc": st["gc"], "load_average_before": load_before, "load_average_after":
                os.getloadavg(),
            "loop_nice": st.get("loop_nice"),
            "bare_loop_same_time": st["bare_loop"],
        }
        out["rates"][f"{rate:g}"] = summary
        target = float(rc.jitter_p99_target_ms)
        print(f"bridge {rate:g} Hz for {st['duration_s']:.1f} s: achieved {st['achieved_rate_hz']:.2f} Hz, "
              f"jitter p50 {jit['p50']:.3f} ms p99 {jit['p99']:.3f} ms "
              f"({jit['p99'] / target:.2f}x the {target:g} ms target), deadline misses "
              f"{st['deadline_misses']} {st['deadline_miss_kinds']}, controller latency p50 "
              f"{lat['p50']:.2f} ms p99 {lat['p99']:.2f} ms max {lat['max']:.2f} ms "
              f"({lat['p99'] / period_ms:.2f}x the period), stops {st['stop_counts']}")
        bare = st["bare_loop"]
        if bare is not None:
            bj = bare["period_jitter_ms"]
            print(f"bridge {rate:g} Hz peer, a bare {rate:g} Hz loop (no work) in the harness at "
                  f"the same time: jitter p99 {bj['p99']:.3f} ms (bridge/bare "
                  f"{jit['p99'] / max(bj['p99'], 1e-9):.2f}x), deadline misses "
                  f"{bare['deadline_misses']} {bare['deadline_miss_kinds']}, start lateness max "
                  f"{bare['start_lateness_ms']['max']:.1f} ms, steal {bare['machine_steal_s']:.2f} s")
        print(f"bridge {rate:g} Hz late ticks: {len(misses)} recorded; with hypervisor steal "
              f"{summary['late_ticks_with_machine_steal']}, slow controller "
              f"{summary['late_ticks_with_slow_controller']}, late wake-up "
              f"{summary['late_ticks_with_late_wake_up']}; steal during the loop "
              f"{st['machine_steal_s_in_loop']:.2f} s; load average before "
              f"{load_before[0]:.2f}")
        ev = st["startup_events_s"]
        print(f"bridge {rate:g} Hz start-up: first command {st['startup_to_first_command_s']:.2f} s "
              f"after the process started ({st['spawn_to_first_command_s']:.2f} s from spawn here; "
              f"target 2 s): planner spawned {ev.get('planner_spawned', math.nan):.2f}, JAX "
              f"imported {ev.get('jax_imported', math.nan):.2f}, planner ready "
              f"{ev.get('planner_ready', math.nan):.2f}, first plan "
              f"{ev.get('first_plan', math.nan):.2f}, artifact loaded + warm "
              f"{ev.get('artifact_loaded', math.nan):.2f} (load {st['artifact_load_s']:.2f} s)")
    out["load_average"] = os.getloadavg()
    return out


if __name__ == "__main__":
    defaults = OmegaConf.load(Path(CONFIG_DIR) / "bench" / "bridge.yaml")
    config = OmegaConf.merge(defaults, OmegaConf.from_cli(sys.argv[1:]))
    print(json.dumps(run(config), indent=2))
