"""The bridge's timing with ROS 2 on (issue 22) against jaxwheel-chair-sim.

A ROS 2 system stands beside the bridge: tests/bridge/ros2_peer.py (a cyclonedds-only process)
relays the chair's LiDAR (360 beams, 10 Hz) as LaserScan on /scan, sends the goals on
/goal_pose (a new one at each arrival, between ``goal_a`` and ``goal_b``) and subscribes to
everything the bridge publishes (/tf, /odom, /plan, /local_plan, /via_points, /map,
/diagnostics). The bridge (``ros2.enabled=true``, no scan socket, default controller) runs at
``rate_hz`` for ``duration_s``. Figures from its stats (deadline misses, period jitter,
controller latency), beside a bare no-work loop at the same rate in this process
(jaxwheel.apps.benchmarks.bridge._BareLoop: the host's own floor) and the load average. One
JSON on stdout and in ``out``.

    python experiments/bridge_ros2.py                        # 60 s at 20 Hz
    python experiments/bridge_ros2.py artifact=/path/to/art  # an exported default controller
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from omegaconf import OmegaConf

from jaxwheel.apps.benchmarks.bridge import _BareLoop, _Proc, work_and_artifact

PEER = Path(__file__).resolve().parents[1] / "tests" / "bridge" / "ros2_peer.py"
DEFAULTS = {
    "duration_s": 60.0,
    "rate_hz": 20.0,
    "domain_id": 91,  # a DDS domain of its own
    "interface": "lo",
    "goal_a": [-4.0, 0.0, 0.0],
    "goal_b": [4.0, 0.0, 0.0],
    "artifact": "",  # "" = export the default controller for rate_hz into work_dir
    "work_dir": "",  # "" = a fresh temporary directory
    "out": "",  # "" = work_dir/bridge_ros2.json
    "bridge_overrides": [],
}


def _event(proc: _Proc, name: str, timeout: float) -> dict:
    while True:
        obj = proc.event(timeout)
        if obj is None:
            raise RuntimeError(f"no {name} from {proc.p.args[:3]}: " + "\n".join(proc.err[-20:]))
        if obj.get("event") == name:
            return obj


def _start(cfg, artifact: Path, stats: Path) -> tuple[_Proc, _Proc, _Proc]:
    a = cfg.goal_a
    sim = _Proc([sys.executable, "-m", "jaxwheel.bridge.chair_sim", "lidar.n_beams=360",
                 "lidar.range_max=10.0", f"start_pose=[{a[0]},{a[1]},{a[2]}]"])
    pty = sim.lines.get(timeout=180)
    ready = _event(sim, "ready", 60)
    peer = _Proc([sys.executable, str(PEER), str(cfg.domain_id), str(ready["scan_port"])])
    _event(peer, "ready", 60)
    bridge = _Proc([sys.executable, "-m", "jaxwheel.bridge.runtime", f"port={pty}",
                    f"artifact={artifact}", f"control_rate_hz={cfg.rate_hz}",
                    f"initial_pose=[{a[0]},{a[1]},{a[2]}]", f"max_run_s={cfg.duration_s}",
                    f"stats_path={stats}", "ros2.enabled=true",
                    f"ros2.domain_id={cfg.domain_id}", f"ros2.interface={cfg.interface}",
                    *cfg.bridge_overrides])
    return sim, peer, bridge


def _goal(peer: _Proc, goal) -> None:
    peer.p.stdin.write("goal {} {} {}\n".format(*goal))
    peer.p.stdin.flush()


def _drive(cfg, peer: _Proc, bridge: _Proc) -> tuple[dict | None, int]:
    """Goals a <-> b over /goal_pose until the bridge exits; the bare loop's figures."""
    goals, n_goal, bare = [list(cfg.goal_a), list(cfg.goal_b)], 1, None
    while bridge.p.poll() is None or not bridge.lines.empty():
        obj = bridge.event(0.5)
        kind = obj.get("event") if obj else None
        if kind == "running":
            _goal(peer, goals[1])
        elif kind == "first_command" and bare is None:
            bare = _BareLoop(cfg.rate_hz)
        elif kind == "arrived":
            n_goal += 1
            _goal(peer, goals[n_goal % 2])
        elif kind in ("stop", "goal_ignored", "goal_moved"):
            print(json.dumps(obj), file=sys.stderr, flush=True)
    return (bare.stop() if bare is not None else None), n_goal - 1


def main(argv: list[str] | None = None) -> dict:
    cfg = OmegaConf.merge(OmegaConf.create(DEFAULTS), OmegaConf.from_cli(argv or sys.argv[1:]))
    work, artifact = work_and_artifact(cfg, "bridge_ros2_")
    stats_path = work / "stats_ros2.json"
    stats_path.unlink(missing_ok=True)
    load_before = os.getloadavg()
    sim, peer, bridge = _start(cfg, artifact, stats_path)
    try:
        bare, arrivals = _drive(cfg, peer, bridge)
        peer.p.stdin.write("summary\n")
        peer.p.stdin.flush()
        received = _event(peer, "summary", 30)["got"]
    finally:
        for proc in (bridge, peer, sim):
            proc.kill()
    st = json.loads(stats_path.read_text())
    out = {"load_before": load_before, "load_after": os.getloadavg(), "arrivals": arrivals,
           **{k: st.get(k) for k in ("ticks", "achieved_rate_hz", "deadline_misses",
                                     "deadline_miss_kinds", "period_jitter_ms",
                                     "controller_latency_ms", "stop_counts", "ros2",
                                     "machine_steal_s_in_loop", "goals_reached")},
           "peer_received": received, "bare_loop_same_time": bare}
    text = json.dumps(out, indent=1)
    print(text)
    Path(cfg.out or work / "bridge_ros2.json").write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
