"""The deploy artifact: same commands as the in-process controller, no retracing, refusals."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from jaxwheel.bridge import export as E
from jaxwheel.control.interface import ControlInput
from jaxwheel.maps.grid import OccupancyGrid
from jaxwheel.maps.sdf import signed_distance_field


@pytest.fixture(scope="module")
def reference(artifact_dir):
    """The in-process controller of the artifact's config, compiled (one cycle run) before the
    artifact is loaded: loading points JAX's compilation cache at the artifact's own, and the
    export's in-process compile of this very program sits in the shared one."""
    from jaxwheel.bridge.manifest import read_manifest
    from jaxwheel.control import make_controller

    cfg, robot = E.manifest_configs(read_manifest(str(artifact_dir)), str(artifact_dir))
    controller = make_controller(cfg, robot, dt=0.05)
    _drive(controller, n=1)
    return controller


@pytest.fixture(scope="module")
def deployed(artifact_dir, reference):
    return E.load_artifact(str(artifact_dir), control_rate_hz=20.0, sdf_shape=(120, 120))


def _inputs():
    d = np.zeros((120, 120), np.int8)
    d[50:70, 70:76] = 100
    sdf = signed_distance_field(OccupancyGrid(d, 0.05, (-3.0, -3.0, 0.0)))
    path = np.array([[-2.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.8, 0.5], [1.5, 0.8, 0.0]])
    return sdf, path


def _drive(controller, n=6):
    """A few closed-loop cycles on a unicycle so warm starts and u_prev are exercised."""
    sdf, path = _inputs()
    pose, vel, cmds, statuses = np.array([-2.0, 0.1, 0.0]), np.zeros(2), [], []
    controller.reset()
    controller.set_plan(path)
    for k in range(n):
        out = controller.compute(ControlInput(pose=pose, velocity=vel, goal=path[-1], sdf=sdf,
                                              time=0.05 * k))
        cmds.append(np.asarray(out.command, float))
        statuses.append(out.status)
        vel = cmds[-1]
        pose = pose + 0.05 * np.array([vel[0] * np.cos(pose[2]), vel[0] * np.sin(pose[2]), vel[1]])
    return np.array(cmds), statuses


def test_artifact_gives_the_in_process_controllers_commands(deployed, reference):
    got, st_got = _drive(deployed.controller)
    want, st_want = _drive(reference)
    assert st_got == st_want
    assert np.abs(want).max() > 0.01  # the chair is actually commanded to move
    np.testing.assert_allclose(got, want, atol=1e-5)


def _drive_map_change(controller, sdfs, n_each=3):
    """Closed-loop cycles on one map, then on another (a new SDF object mid-run)."""
    _, path = _inputs()
    pose, vel, cmds = np.array([-2.0, 0.1, 0.0]), np.zeros(2), []
    controller.reset()
    controller.set_plan(path)
    for k in range(n_each * len(sdfs)):
        out = controller.compute(ControlInput(pose=pose, velocity=vel, goal=path[-1],
                                              sdf=sdfs[k // n_each], time=0.05 * k))
        cmds.append(np.asarray(out.command, float))
        vel = cmds[-1]
        pose = pose + 0.05 * np.array([vel[0] * np.cos(pose[2]), vel[0] * np.sin(pose[2]), vel[1]])
    return np.array(cmds)


def test_artifact_follows_a_new_map_like_the_in_process_controller(deployed, reference):
    # The programs keep the device copies of inputs passed again unchanged (the same array
    # objects); a new map must reach the step, not the copy of the old one.
    sdf_a, _ = _inputs()
    d = np.zeros((120, 120), np.int8)
    d[58:64, 34:46] = 100  # a wall just ahead of the chair
    sdf_b = signed_distance_field(OccupancyGrid(d, 0.05, (-3.0, -3.0, 0.0)))
    got = _drive_map_change(deployed.controller, [sdf_a, sdf_b])
    want = _drive_map_change(reference, [sdf_a, sdf_b])
    np.testing.assert_allclose(got, want, atol=1e-5)
    same_map = _drive_map_change(reference, [sdf_a, sdf_a])
    assert np.abs(same_map[3:] - want[3:]).max() > 1e-3  # the new map changed the commands


def test_deployed_controller_never_traces_python_controller_code(deployed, monkeypatch):
    import jaxwheel.control.controller as ctrl
    import jaxwheel.control.cost as cost
    import jaxwheel.control.mpc as mpc
    import jaxwheel.control.problem as problem

    def boom(*a, **k):
        raise AssertionError("Python controller code was called")

    # Any retrace of the cycle would call these Python functions; the programs must not. (The
    # module-level step and pack are not called at all: the programs were passed in.)
    for module, name in ((ctrl, "_solve"), (ctrl, "controller_step"), (ctrl, "pack_sdf"),
                         (problem, "via_points"), (mpc, "total_cost"), (cost, "pack_sdf")):
        monkeypatch.setattr(module, name, boom)
    cmds, statuses = _drive(deployed.controller, n=3)
    assert np.all(np.isfinite(cmds)) and statuses[0] == "ok"
    assert deployed.controller.step_fn is deployed.programs["step"]
    assert deployed.controller.pack_fn is deployed.programs["pack"]


def test_interface_hash_and_hooks_unchanged_by_injection():
    # The programs' names as format-2 artifacts recorded them (when the bridge patched these
    # module functions): artifacts exported before the change still load.
    assert E.program_names() == {"step": "controller_step", "pack": "pack_sdf"}


def test_manifest_records_versions_and_config(artifact_dir, deployed):
    import jax

    import jaxwheel

    m = deployed.manifest
    assert m["jaxwheel_version"] == jaxwheel.__version__ and m["jax_version"] == jax.__version__
    assert m["controller"]["solver"]["n_samples"] == 16 and m["robot"]["tread"] == 0.496
    assert m["sdf_shape"] == [120, 120]
    for fname, digest in m["files"].items():
        assert hashlib.sha256((artifact_dir / fname).read_bytes()).hexdigest() == digest


def test_manifest_records_provenance(deployed):
    from jaxwheel.provenance import git_info

    p = deployed.manifest["provenance"]
    assert p["git_commit"] == git_info()["git_commit"] and p["git_source"] == "git"
    assert p["config_hash"] == E.model_config_hash(deployed.controller_cfg, deployed.robot)
    assert deployed.manifest["interface_hash"] == E.interface_hash()
    for key in ("git_dirty", "version", "jax", "jaxlib", "cpu", "date"):
        assert key in p, key


@pytest.fixture
def copy(artifact_dir, tmp_path):
    dst = tmp_path / "art"
    shutil.copytree(artifact_dir, dst)
    return dst


def _rewrite_manifest(path, **changes):
    m = json.loads((path / E.MANIFEST).read_text())
    m.update(changes)
    data = json.dumps(m).encode()
    (path / E.MANIFEST).write_bytes(data)
    (path / E.CHECKSUM).write_text(hashlib.sha256(data).hexdigest())


def test_corrupt_program_refused(copy):
    blob = bytearray((copy / "step.jaxexport").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (copy / "step.jaxexport").write_bytes(bytes(blob))
    with pytest.raises(E.ArtifactError, match=r"step\.jaxexport: checksum mismatch"):
        E.load_artifact(str(copy))


def test_edited_manifest_refused(copy):
    text = (copy / E.MANIFEST).read_text().replace('"n_samples": 16', '"n_samples": 17')
    (copy / E.MANIFEST).write_text(text)
    with pytest.raises(E.ArtifactError, match="manifest.json: checksum mismatch with CHECKSUM"):
        E.load_artifact(str(copy))


def test_mismatches_refused(copy):
    with pytest.raises(E.ArtifactError, match="control_rate_hz=50"):
        E.load_artifact(str(copy), control_rate_hz=50.0)
    with pytest.raises(E.ArtifactError, match=r"\[120, 120\] cells.*\[240, 240\]"):
        E.load_artifact(str(copy), sdf_shape=(240, 240))
    _rewrite_manifest(copy, format=1)  # before provenance: a static version string
    with pytest.raises(E.ArtifactError, match="format 1, this jaxwheel reads format 2"):
        E.load_artifact(str(copy))


def test_missing_and_unreadable_refused(copy, tmp_path):
    with pytest.raises(E.ArtifactError, match="artifact directory not found"):
        E.load_artifact(str(tmp_path / "nope"))
    (copy / "pack.jaxexport").write_bytes(b"not a flatbuffer")
    m = json.loads((copy / E.MANIFEST).read_text())
    m["files"]["pack.jaxexport"] = hashlib.sha256(b"not a flatbuffer").hexdigest()
    _rewrite_manifest(copy, files=m["files"])
    with pytest.raises(E.ArtifactError, match="pack.jaxexport: cannot deserialise"):
        E.load_artifact(str(copy))


def test_wrong_input_shape_refused_not_recompiled(deployed):
    sdf = signed_distance_field(OccupancyGrid(np.zeros((50, 50), np.int8), 0.05))
    _, path = _inputs()
    deployed.controller.set_plan(path)
    with pytest.raises(E.ArtifactError, match="expects"):
        deployed.controller.compute(ControlInput(pose=np.zeros(3), velocity=np.zeros(2),
                                                 goal=path[-1], sdf=sdf))


def test_export_cli_reports_bad_config(capsys):
    assert E.main(["sdf_shape=[1]"]) == 2
    assert "sdf_shape" in capsys.readouterr().err


def test_artifact_from_another_commit_loads_with_a_warning(copy, capsys):
    m = json.loads((copy / E.MANIFEST).read_text())
    other = {**m["provenance"], "git_commit": "0123456789ab" + "0" * 28, "git_dirty": True,
             "version": "0.1.1.dev3+g012345678.d20260101"}
    _rewrite_manifest(copy, provenance=other)
    art = E.load_artifact(str(copy))
    err = capsys.readouterr().err
    assert "exported from commit 0123456789ab (jaxwheel 0.1.1.dev3" in err
    assert "exported from a tree with local changes" in err
    assert art.manifest["provenance"]["git_commit"].startswith("0123456789ab")


def test_changed_program_interface_refused(copy, monkeypatch):
    from typing import NamedTuple

    pytrees = E.serializable_pytrees()
    name = next(n for n in pytrees if n.endswith(".MPCState"))
    fields = pytrees[name]._fields
    swapped = NamedTuple("MPCState", [(f, object) for f in (fields[1], fields[0], *fields[2:])])
    monkeypatch.setattr(E, "serializable_pytrees", lambda: {**pytrees, name: swapped})
    with pytest.raises(E.ArtifactError, match="program interface .* its pytrees changed"):
        E.load_artifact(str(copy))


def test_config_read_differently_refused(copy):
    # A manifest from a commit whose controller schema lacked a field: this jaxwheel would fill
    # in its default, which the compiled programs never saw.
    m = json.loads((copy / E.MANIFEST).read_text())
    del m["controller"]["solver"]["n_samples"]
    _rewrite_manifest(copy, controller=m["controller"])
    with pytest.raises(E.ArtifactError, match="reads its controller and robot sections as"):
        E.load_artifact(str(copy))


@pytest.mark.parametrize(("exported", "running", "expected"), [
    ({"git_commit": "a" * 40, "git_dirty": False}, {"git_commit": "a" * 40, "git_dirty": False},
     []),
    ({"git_commit": "a" * 40, "git_dirty": False}, {"git_commit": "a" * 9, "git_dirty": False},
     []),  # the short commit parsed from an installed version string
    ({"git_commit": "a" * 40, "git_dirty": False}, {"git_commit": "b" * 40, "git_dirty": False},
     ["exported from commit aaaaaaaaaaaa"]),
    ({"git_commit": "a" * 40, "git_dirty": True}, {"git_commit": "a" * 40, "git_dirty": True},
     ["exported from a tree with local changes", "running from a tree with local changes"]),
    ({"git_commit": None, "git_dirty": None}, {"git_commit": "a" * 40, "git_dirty": False},
     ["cannot tell whether"]),
])
def test_provenance_warnings(exported, running, expected):
    from jaxwheel.bridge.manifest import provenance_warnings

    got = provenance_warnings(exported, running)
    assert len(got) == len(expected)
    for message, start in zip(got, expected, strict=True):
        assert message.startswith(start), message


def test_default_config_paths_resolve_in_the_package_from_any_directory(tmp_path, monkeypatch):
    from jaxwheel.errors import ConfigError

    monkeypatch.chdir(tmp_path)
    found = E._config_file("configs/controller/slerp_mpc.yaml", "controller")
    assert found.endswith("jaxwheel/configs/controller/slerp_mpc.yaml")
    (tmp_path / "mine.yaml").write_text("horizon: 20\n")
    assert E._config_file("mine.yaml", "controller") == "mine.yaml"  # the user's own file first
    with pytest.raises(ConfigError, match=r"nope.yaml: controller config file not found"):
        E._config_file("nope.yaml", "controller")
