"""controller=ipopt_mpc: Ipopt every cycle behind the shared supervisor (solve, warm start,
failed / late solves take the brake path, the interpolant's map limit at start-up)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from jaxwheel.control import ControlInput, make_controller  # noqa: E402
from jaxwheel.control.interface import STATUS_INFEASIBLE, STATUS_OK, STATUS_RECOVERING  # noqa: E402
from jaxwheel.control.ipopt_config import IpoptMPCConfig  # noqa: E402
from jaxwheel.control.ipopt_controller import SUCCESS, solve_stats  # noqa: E402
from jaxwheel.errors import ConfigError  # noqa: E402
from tests.control.conftest import make_sdf, straight_path  # noqa: E402

SMALL = dict(horizon=10, safety=dict(horizon_s=1.0))
SDF = make_sdf(shape=(40, 100))  # 2 x 5 m, free


def controller(robot, **ipopt):
    cfg = IpoptMPCConfig(**SMALL, ipopt={"time_limit_s": 5.0, **ipopt})
    return make_controller(cfg, robot, 0.1)


def drive(ctl, cycles, pose=(0.5, 1.0, 0.0)):
    ctl.reset()
    ctl.set_plan(straight_path(0.5, 4.0, 1.0))
    pose, outs = np.asarray(pose, float), []
    for _ in range(cycles):
        out = ctl.compute(ControlInput(pose=pose, velocity=np.zeros(2),
                                       goal=np.array([4.0, 1.0, 0.0]), sdf=SDF))
        outs.append(out)
        pose = pose + 0.1 * out.command[0] * np.array([1.0, 0.0, 0.0])
    return outs


@pytest.fixture(scope="module")
def ctl(robot):
    return controller(robot)


def test_solves_every_cycle_warm_started_and_drives(ctl):
    ctl.solve_log.clear()
    outs = drive(ctl, 4)
    assert [o.status for o in outs] == [STATUS_OK] * 4
    log = ctl.solve_log
    stats = solve_stats(log)
    assert stats["solves"] == 4 and stats["failed"] == 0 and stats["warm"] == 3
    assert stats["cpu_ms"]["max"] == max(r.cpu_ms for r in log) > 0
    assert [r.warm for r in log] == [False, True, True, True]
    assert all(r.status in SUCCESS and r.iterations >= 1 for r in log)
    assert outs[-1].command[0] > 0.0  # along the path
    assert outs[-1].prediction.shape == (SMALL["horizon"] + 1, 3)


def test_a_failed_solve_brakes_and_drops_the_warm_start(robot):
    ctl = controller(robot, max_iter=1)
    outs = drive(ctl, 2)
    assert outs[0].status == STATUS_INFEASIBLE  # brake, then (stopped) rotate in place
    assert outs[1].status == STATUS_RECOVERING and "rotating in place" in outs[1].message
    assert all("ipopt: Maximum_Iterations_Exceeded" in o.message for o in outs)
    assert [r.warm for r in ctl.solve_log] == [False, False]
    np.testing.assert_array_equal(outs[0].command, 0.0)  # braking from standstill
    assert ctl.recovery.failed_cycles == 2


@pytest.mark.parametrize("clock", ["cpu", "wall"])
def test_a_late_solve_fails_the_cycle(robot, clock):
    ctl = controller(robot, time_limit_s=1e-6, time_clock=clock)
    out = drive(ctl, 1)[0]
    assert out.status == STATUS_INFEASIBLE and "ipopt:" in out.message
    assert not ctl.solve_log[0].ok
    if clock == "cpu":  # Ipopt runs to the end, the controller finds it late
        assert f"late: {ctl.solve_log[0].cpu_ms:.0f} ms cpu > 0 ms" in out.message
    else:  # Ipopt stops itself
        assert "Maximum_WallTime_Exceeded" in out.message or "late:" in out.message


def test_a_map_above_the_interpolant_limit_is_a_config_error_at_start_up(robot):
    ctl = controller(robot, max_grid_cells=100)
    with pytest.raises(ConfigError, match="max_grid_cells"):
        drive(ctl, 1)


def test_an_unknown_backend_is_a_config_error():
    with pytest.raises(ConfigError, match="ipopt.backend"):
        IpoptMPCConfig(ipopt={"backend": "xyz"})
