"""A synthetic episode record (unicycle on an arc) shared by the io tests."""

from __future__ import annotations

import numpy as np
import pytest

from jaxwheel.sim.record import EpisodeRecord, PlanSnapshot, ScanRecord
from jaxwheel.sim.worlds import paper_corridor


def synthetic_record(steps: int = 40, dt: float = 0.1, n_beams: int = 90) -> EpisodeRecord:
    rng = np.random.default_rng(1)
    t = np.arange(steps) * dt
    v = np.full(steps, 0.3)
    w = 0.1 * np.sin(t)
    pose = np.zeros((steps, 3))
    pose[0] = (-2.0, -0.5, 0.0)
    for k in range(1, steps):
        x, y, th = pose[k - 1]
        pose[k] = (x + v[k - 1] * dt * np.cos(th), y + v[k - 1] * dt * np.sin(th),
                   th + w[k - 1] * dt)
    command = np.stack([v, w], -1)
    horizon = 5
    prediction = [pose[k] + np.linspace(0, 1, horizon + 1)[:, None] * [0.3, 0.0, 0.0]
                  if k % 3 else None for k in range(steps)]
    angles_min, inc = -np.pi, 2 * np.pi / n_beams
    return EpisodeRecord(
        name="synthetic", seed=0, controller="test", dt=dt,
        goals=np.array([[4.9, 0.5, 0.0]]), start=pose[0].copy(), t=t, pose_true=pose,
        pose_est=pose + rng.normal(0, 0.01, pose.shape), command=command,
        velocity_true=command * 0.95, velocity_measured=command * 0.97,
        status=["ok"] * (steps - 1) + ["arrived"], goal_index=np.zeros(steps, int),
        solve_ms=rng.uniform(1, 5, steps), clearance=np.linspace(0.5, 0.3, steps),
        prediction=prediction, via_points=[None] * steps, reference=[None] * steps,
        plans=[PlanSnapshot(0.0, np.stack([np.linspace(-2, 4.9, 20), np.linspace(-0.5, 0.5, 20),
                                           np.zeros(20)], -1)),
               PlanSnapshot(2.0, np.stack([np.linspace(-1.4, 4.9, 15),
                                           np.linspace(-0.5, 0.5, 15), np.zeros(15)], -1))],
        scans=ScanRecord(t=t[::2], ranges=rng.uniform(0.5, 5, (len(t[::2]), n_beams)).astype(
            np.float32), mount_pose=pose[::2] + [0.6, 0.2, 0.0], angle_min=angles_min,
            angle_increment=inc, range_min=0.1, range_max=20.0),
        footprint=np.array([[-0.25, -0.277], [0.735, -0.277], [0.735, 0.277], [-0.25, 0.277]]),
        true_map=paper_corridor(),
    )


@pytest.fixture(scope="session")
def record() -> EpisodeRecord:
    return synthetic_record()
