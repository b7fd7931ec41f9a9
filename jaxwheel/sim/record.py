"""What one closed-loop episode leaves behind: the per-step record and the summary.

:class:`EpisodeRecord` holds plain numpy arrays (one row per control step, SI units, map frame) and
is what the figure, CSV and rosbag writers read (``jaxwheel.viz``, ``jaxwheel.io``).
:class:`EpisodeSummary` is the small JSON-able result (``summary.json``, one row of ``results.json``).

Step ``k`` of the record is the state *at* time ``t[k]`` (before the command ``command[k]`` is
applied for one control period); the last row is the final state with a zero command.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.sim.outcomes import goal_errors, path_length, rms_jerk

# Episode outcomes.
OUTCOME_REACHED = "reached"
OUTCOME_SAFE_STOP = "safe_stop"
OUTCOME_COLLISION = "collision"
OUTCOME_TIMEOUT = "timeout"
OUTCOME_ERROR = "error"
OUTCOMES = (OUTCOME_REACHED, OUTCOME_SAFE_STOP, OUTCOME_COLLISION, OUTCOME_TIMEOUT, OUTCOME_ERROR)


@dataclass
class PlanSnapshot:
    """A global path as planned at time ``t`` (for /plan and the trajectory figure)."""

    t: float
    poses: np.ndarray  # (M, 3)
    goal_index: int = 0


@dataclass
class ScanRecord:
    """LiDAR scans as published: ``ranges[k]`` taken at ``t[k]`` from ``mount_pose[k]``.

    Beam ``j`` points at ``angle_min + j * angle_increment`` in the sensor frame; ``inf`` = no
    return within ``range_max`` (ROS LaserScan convention).
    """

    t: np.ndarray  # (S,)
    ranges: np.ndarray  # (S, B) float32 metres
    mount_pose: np.ndarray  # (S, 3) sensor pose in the map frame (true pose)
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float


@dataclass
class EpisodeRecord:
    """Per-step arrays of one episode (``T`` control steps incl. the final state)."""

    name: str
    seed: int
    controller: str
    dt: float  # control period [s]
    goals: np.ndarray  # (G, 3) the goal sequence
    start: np.ndarray  # (3,)
    t: np.ndarray  # (T,) sim time [s]
    pose_true: np.ndarray  # (T, 3) ground-truth base_link pose
    pose_est: np.ndarray  # (T, 3) odometry estimate (what the controller sees)
    command: np.ndarray  # (T, 2) v, w sent (cmd_vel)
    velocity_true: np.ndarray  # (T, 2) actual v, w after lag/limits/disturbance
    velocity_measured: np.ndarray  # (T, 2) v, w from odometry (noisy)
    status: list[str]  # (T,) controller status per step
    goal_index: np.ndarray  # (T,) int, index into ``goals`` being pursued
    solve_ms: np.ndarray  # (T,) controller compute time [ms]
    clearance: np.ndarray  # (T,) footprint-to-obstacle distance in the true map [m]
    # Optional per-step controller outputs (None where the controller returned none).
    prediction: list[np.ndarray | None] = field(default_factory=list)  # (N+1, 3)
    via_points: list[np.ndarray | None] = field(default_factory=list)  # (n_via, 3)
    reference: list[np.ndarray | None] = field(default_factory=list)  # (N+1, 3)
    plans: list[PlanSnapshot] = field(default_factory=list)
    scans: ScanRecord | None = None
    # Geometry for figures.
    footprint: np.ndarray | None = None  # (4, 2) rectangle corners in base_link [m], CCW
    lidar_mount: tuple[float, float, float] | None = None  # (x, y, yaw) of the LiDAR in base_link
    true_map: OccupancyGrid | None = None
    known_map: OccupancyGrid | None = None  # the mapper's final map (== true map if map_known)
    # Moving people (empty when none): positions (T, P, 2), radii (P,).
    people_xy: np.ndarray | None = None
    people_radius: np.ndarray | None = None
    events: list[tuple[float, str]] = field(default_factory=list)  # (t, text) e.g. replans
    summary: EpisodeSummary | None = None

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])

    def latest_plan(self) -> np.ndarray | None:
        return self.plans[-1].poses if self.plans else None


def _clean(value: Any) -> Any:
    """JSON-safe: numpy -> Python, non-finite floats -> None."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass
class EpisodeSummary:
    """The JSON-able result of one episode (``summary.json``)."""

    name: str
    seed: int
    controller: str
    outcome: str  # one of OUTCOMES
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    path_length_m: float = 0.0
    min_clearance_m: float = float("nan")
    final_pose: list[float] = field(default_factory=lambda: [float("nan")] * 3)
    goal_position_error_m: float = float("nan")
    goal_heading_error_rad: float = float("nan")
    control_steps: int = 0
    solve_ms: dict[str, float] = field(
        default_factory=lambda: {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    )
    message: str = ""
    map: str = ""
    goals_reached: int = 0
    goals_skipped: list[int] = field(default_factory=list)  # given up (sim.skip_unreachable_goals)
    goals_total: int = 1
    # Simulated / wall-clock time after the first control step (which includes JIT compilation
    # on a fresh process: first_step_wall_s).
    realtime_factor: float = float("nan")
    first_step_wall_s: float = 0.0
    # The same ratio with this process's CPU time (all threads) instead of wall time: on a shared
    # machine it says what the loop would do with the CPU to itself.
    realtime_factor_cpu: float = float("nan")
    replans: int = 0
    # Where the wall time goes: mean ms per control step of each stage of the loop (scan,
    # mapping, sdf, planning, controller, physics, other = the loop's own bookkeeping), after
    # the first step (see realtime_factor).
    stage_ms: dict[str, float] = field(default_factory=dict)
    rms_jerk: float = float("nan")  # comfort: RMS of d(accel)/dt of the true forward velocity
    # Ride comfort from the executed motion (jaxwheel.sim.comfort.comfort_metrics): rotation
    # beyond the plan, w saturation and reversals, accelerations, jerks, ISO 2631-1 W_d RMS.
    comfort: dict[str, Any] = field(default_factory=dict)
    # The estimated pose against the true one (sim.localization=lidar: evo's ATE/RPE, wheel
    # odometry's alone, KISS-ICP frames; jaxwheel.sim.localization): {"mode": "true"} otherwise.
    localization: dict[str, Any] = field(default_factory=dict)
    # What happened on the way (replans, safe stops, goals, a person walking into the stopped
    # chair): [{"t_s", "until_s", "event"}], an event repeated on consecutive steps collapsed
    # into one entry lasting from t_s to until_s (see collapse_events).
    events: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def from_record(
        cls,
        record: EpisodeRecord,
        *,
        outcome: str,
        message: str,
        min_clearance_m: float,
        goals_skipped: list[int],
        replans: int,
        timing: LoopTiming,
        map_path: str = "",
        comfort: dict[str, Any] | None = None,
        localization: dict[str, Any] | None = None,
    ) -> EpisodeSummary:
        """The summary of a finished episode: what the loop decided (outcome, message, skipped
        goals, replans), its clearance to people and walls, its wall-clock timing; the rest is
        read from the record."""
        goals = record.goals
        goal_index = int(record.goal_index[-1])  # len(goals) once the last goal is reached
        pos_err, head_err = goal_errors(record.pose_true[-1], goals[min(goal_index, len(goals) - 1)])
        t, dt = float(record.t[-1]), record.dt
        steps = record.steps - 1  # control steps: every row but the final state's
        steady, steady_cpu = timing.steady_wall_s, timing.steady_cpu_s
        skipped = [int(i) for i in goals_skipped]
        return cls(
            name=record.name,
            seed=int(record.seed),
            controller=record.controller,
            outcome=outcome,
            sim_time_s=t,
            wall_time_s=float(timing.wall_s),
            path_length_m=path_length(record.pose_true),
            min_clearance_m=float(min_clearance_m),
            final_pose=[float(v) for v in record.pose_true[-1]],
            goal_position_error_m=pos_err,
            goal_heading_error_rad=head_err,
            control_steps=int(steps),
            solve_ms=solve_stats(record.solve_ms),
            message=message or (f"reached the final goal; skipped goals {skipped}" if skipped else ""),
            map=map_path,
            goals_reached=goal_index - len(skipped),
            goals_skipped=skipped,
            goals_total=int(len(goals)),
            realtime_factor=float((t - dt) / steady) if steps > 1 and steady > 0 else float("nan"),
            first_step_wall_s=float(timing.first_step_wall_s),
            realtime_factor_cpu=(float((t - dt) / steady_cpu) if steps > 1 and steady_cpu > 0
                                 else float("nan")),
            replans=int(replans),
            stage_ms=dict(timing.stage_ms),
            rms_jerk=rms_jerk(record.velocity_true[:, 0], dt),
            comfort=dict(comfort or {}),
            localization=dict(localization or {}),
            events=collapse_events(record.events, dt),
        )

    def to_dict(self) -> dict[str, Any]:
        return _clean(asdict(self))

    @property
    def reached(self) -> bool:
        return self.outcome == OUTCOME_REACHED


@dataclass(frozen=True)
class LoopTiming:
    """Wall-clock figures of one episode's loop (the summary's timing fields)."""

    wall_s: float  # the whole episode
    first_step_wall_s: float  # the first control step (mostly compilation on a fresh process)
    steady_wall_s: float  # after the first step
    steady_cpu_s: float  # this process's CPU time after the first step
    stage_ms: dict[str, float] = field(default_factory=dict)  # mean ms per step of each stage


@dataclass
class EpisodeLog:
    """What the loop appends while an episode runs; ``Navigator`` turns it into the record."""

    steps: dict[str, list] = field(default_factory=lambda: {k: [] for k in (
        "t", "pose_true", "pose_est", "command", "vel_true", "vel_meas", "status", "goal_index",
        "solve_ms", "clearance", "prediction", "via", "reference", "people")})
    scans_t: list[float] = field(default_factory=list)
    scans_r: list[np.ndarray] = field(default_factory=list)
    scans_p: list[np.ndarray] = field(default_factory=list)
    plans: list[PlanSnapshot] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)

    def append_step(self, t, pose_true, pose_est, command, vel_true, vel_meas, status,
                    goal_index, solve_ms, clearance, out, people_xy) -> None:
        """One row: the state at ``t`` and the command sent (``out``: the controller's output,
        None on the final row)."""
        log = self.steps
        log["t"].append(t)
        log["pose_true"].append(np.asarray(pose_true, float))
        log["pose_est"].append(np.asarray(pose_est, float))
        log["command"].append(np.asarray(command, float))
        log["vel_true"].append(np.asarray(vel_true, float))
        log["vel_meas"].append(np.asarray(vel_meas, float))
        log["status"].append(str(status))
        log["goal_index"].append(int(goal_index))
        log["solve_ms"].append(float(solve_ms))
        log["clearance"].append(float(clearance))
        for key, value in (("prediction", None if out is None else out.prediction),
                           ("via", None if out is None else out.via_points),
                           ("reference", None if out is None else out.reference)):
            log[key].append(None if value is None else np.asarray(value))
        log["people"].append(people_xy)

    def append_scan(self, t: float, ranges: np.ndarray, mount_pose: np.ndarray) -> None:
        self.scans_t.append(t)
        self.scans_r.append(ranges.astype(np.float32))
        self.scans_p.append(mount_pose)


def collapse_events(events: list[tuple[float, str]], dt: float) -> list[dict[str, Any]]:
    """(t, text) events -> [{"t_s", "until_s", "event"}]: the same text at consecutive control
    steps (t within 1.5 dt of the previous) is one entry, e.g. a person leaning on the chair
    for several steps."""
    out: list[dict[str, Any]] = []
    for t, text in events:
        last = out[-1] if out else None
        if last is not None and last["event"] == text and t - last["until_s"] <= 1.5 * dt:
            last["until_s"] = float(t)
        else:
            out.append({"t_s": float(t), "until_s": float(t), "event": str(text)})
    return out


def solve_stats(solve_ms: np.ndarray) -> dict[str, float]:
    x = np.asarray(solve_ms, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "median": float(np.median(x)),
        "p99": float(np.percentile(x, 99)),
        "max": float(np.max(x)),
    }


def error_summary(
    name: str, seed: int, controller: str, message: str, map_path: str = ""
) -> EpisodeSummary:
    """The summary of an episode that could not run (bad input)."""
    return EpisodeSummary(
        name=name, seed=seed, controller=controller, outcome=OUTCOME_ERROR, message=message,
        map=map_path,
    )
