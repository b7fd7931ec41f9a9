"""The bridge's localisation against jaxwheel-chair-sim (issue 20 item 5): timing and pose error.

The chair simulator sends RS-Helios clouds (10 Hz) in a 12 m room with five boxes, its wheels
off by ``wheel_radius_error``; the bridge drives the default controller at ``rate_hz`` between
two goals (a new one at each arrival) for ``duration_s`` with ``localization.mode=<mode>``.
The simulator's truth (its status lines every ``truth_interval_s``, CLOCK_MONOTONIC) is
interpolated at each bridge status line's ``pose_monotonic_s``: the error of the estimate
(``pose_map``) and of raw odometry (``pose``). Timing from the bridge's stats (deadline misses,
jitter, controller latency; the localiser's per-frame time), beside a bare no-work loop at the
same rate (jaxwheel.apps.benchmarks.bridge._BareLoop: the host's own floor). One JSON on stdout
and in ``out``.

    python experiments/bridge_localization.py                          # auto, 60 s
    python experiments/bridge_localization.py mode=odometry wheel_radius_error=[0,0]
"""

from __future__ import annotations

import json
import os
import socket
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from jaxwheel.apps.benchmarks.bridge import _BareLoop, _free_udp_port, _Proc, work_and_artifact

DEFAULTS = {
    "mode": "auto",  # bridge localization.mode
    "duration_s": 60.0,
    "rate_hz": 20.0,
    "wheel_radius_error": [0.02, 0.0],  # the chair simulator's (right, left)
    "goal_a": [-4.0, 0.0, 0.0],
    "goal_b": [4.0, 0.5, 0.0],
    "truth_interval_s": 0.05,
    "status_interval_s": 0.1,
    "artifact": "",  # "" = export the default controller for rate_hz into work_dir
    "work_dir": "",  # "" = a fresh temporary directory
    "out": "",  # "" = work_dir/bridge_localization_<mode>.json
    "bridge_overrides": [],
}
BOXES = ((-1.0, -0.4, 1.0, 1.6), (1.5, 2.3, -2.5, -1.8), (-3.0, -2.4, -3.0, -2.2),
         (3.0, 3.5, 2.0, 3.5), (-0.3, 0.3, -4.5, -4.0))  # x0, x1, y0, y1 (m)


def room_map(work: Path) -> Path:
    """The 12 m x 12 m walled room (0.05 m cells, origin -6, -6) with BOXES: the bridge's map."""
    from jaxwheel.maps.grid import OccupancyGrid
    from jaxwheel.maps.io import save_map

    res, n = 0.05, 240
    d = np.zeros((n, n), np.int8)
    d[:2, :] = d[-2:, :] = d[:, :2] = d[:, -2:] = 100
    for x0, x1, y0, y1 in BOXES:
        d[int((y0 + 6) / res):int((y1 + 6) / res), int((x0 + 6) / res):int((x1 + 6) / res)] = 100
    path = work / "room12.yaml"
    save_map(OccupancyGrid(d, res, (-6.0, -6.0, 0.0)), path)
    return path


def _start(cfg, work: Path, artifact: Path, stats: Path) -> tuple[_Proc, _Proc, int]:
    a, b = cfg.goal_a, cfg.goal_b
    err = ",".join(str(float(e)) for e in cfg.wheel_radius_error)
    sim = _Proc([sys.executable, "-m", "jaxwheel.bridge.chair_sim", f"map_yaml={room_map(work)}",
                 f"start_pose=[{a[0]},{a[1]},{a[2]}]", "lidar.model=helios",
                 f"wheel_radius_error=[{err}]", f"status_interval_s={cfg.truth_interval_s}"])
    pty = sim.lines.get(timeout=180)
    ready = sim.event(60)
    while ready is not None and ready.get("event") != "ready":
        ready = sim.event(60)
    goal_port = _free_udp_port()
    bridge = _Proc([sys.executable, "-m", "jaxwheel.bridge.runtime", f"port={pty}",
                    f"artifact={artifact}", f"control_rate_hz={cfg.rate_hz}",
                    f"initial_pose=[{a[0]},{a[1]},{a[2]}]", f"goal=[{b[0]},{b[1]},{b[2]}]",
                    f"goal_port={goal_port}", f"scan_port={ready['scan_port']}",
                    f"max_run_s={cfg.duration_s}", f"stats_path={stats}",
                    f"status_interval_s={cfg.status_interval_s}",
                    f"localization.mode={cfg.mode}", *cfg.bridge_overrides])
    return sim, bridge, goal_port


def _drive(cfg, sim: _Proc, bridge: _Proc, goal_port: int) -> tuple[list, list, dict | None]:
    """Truth (t, x, y) and bridge (t, estimate x y theta, odometry x y theta) until it exits."""
    truth, est, bare, n_goal = [], [], None, 1
    goals = [list(cfg.goal_a), list(cfg.goal_b)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        while bridge.p.poll() is None or not bridge.lines.empty():
            while not sim.lines.empty():
                obj = sim.event(0)
                if obj and obj.get("event") == "status":
                    truth.append((obj["monotonic_s"], *obj["pose"][:2]))
            obj = bridge.event(0.5)
            kind = obj.get("event") if obj else None
            if kind == "status" and obj.get("pose_monotonic_s"):
                est.append((obj["pose_monotonic_s"], *obj["pose_map"], *obj["pose"]))
            elif kind == "first_command" and bare is None:
                bare = _BareLoop(cfg.rate_hz)
            elif kind == "arrived":
                n_goal += 1
                sock.sendto(json.dumps({"goal": goals[n_goal % 2]}).encode(),
                            ("127.0.0.1", goal_port))
            elif kind in ("stop", "localization_fallback", "localization_lost", "goal_moved"):
                print(json.dumps(obj), file=sys.stderr, flush=True)
    return truth, est, bare.stop() if bare is not None else None


def pose_errors(truth: list, est: list) -> dict:
    """RMSE / max of the estimate's and raw odometry's position error against the truth
    interpolated at each estimate's time (samples outside the truth's span dropped)."""
    T, E = np.asarray(truth, float), np.asarray(est, float)
    E = E[(E[:, 0] > T[0, 0]) & (E[:, 0] < T[-1, 0])]
    tx, ty = np.interp(E[:, 0], T[:, 0], T[:, 1]), np.interp(E[:, 0], T[:, 0], T[:, 2])
    e_est, e_odo = np.hypot(E[:, 1] - tx, E[:, 2] - ty), np.hypot(E[:, 4] - tx, E[:, 5] - ty)
    return {"samples": len(E), "path_m": float(np.hypot(*np.diff(T[:, 1:3], axis=0).T).sum()),
            "estimate_rmse_m": float(np.sqrt(np.mean(e_est**2))), "estimate_max_m": float(e_est.max()),
            "odometry_rmse_m": float(np.sqrt(np.mean(e_odo**2))), "odometry_max_m": float(e_odo.max())}


def main(argv: list[str] | None = None) -> dict:
    cfg = OmegaConf.merge(OmegaConf.create(DEFAULTS), OmegaConf.from_cli(argv or sys.argv[1:]))
    work, artifact = work_and_artifact(cfg, "bridge_loc_")
    stats_path = work / f"stats_{cfg.mode}.json"
    stats_path.unlink(missing_ok=True)
    load_before = os.getloadavg()
    sim, bridge, goal_port = _start(cfg, work, artifact, stats_path)
    try:
        truth, est, bare = _drive(cfg, sim, bridge, goal_port)
    finally:
        bridge.kill()
        sim.kill()
    st = json.loads(stats_path.read_text())
    out = {"mode": cfg.mode, "wheel_radius_error": list(cfg.wheel_radius_error),
           "load_before": load_before, "load_after": os.getloadavg(), **pose_errors(truth, est),
           **{k: st.get(k) for k in ("goals_reached", "achieved_rate_hz", "deadline_misses",
                                     "deadline_miss_kinds", "period_jitter_ms",
                                     "controller_latency_ms", "stop_counts", "plan_ms",
                                     "localization", "machine_steal_s_in_loop")},
           "bare_loop_same_time": bare}
    text = json.dumps(out, indent=1)
    print(text)
    Path(cfg.out or work / f"bridge_localization_{cfg.mode}.json").write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
