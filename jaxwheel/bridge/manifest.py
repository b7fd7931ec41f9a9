"""The deploy artifact's files and their verification, without importing JAX.

The bridge verifies the manifest first (checksums of the manifest and of every listed file,
format) so that it can start its planner process and serial link while JAX loads the programs
(:func:`jaxwheel.bridge.export.load_artifact`, which also refuses a program interface or a
config that the running code reads differently, and warns about another commit:
:func:`provenance_warnings`; docs/bridge.md says why that split).
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import NamedTuple

from jaxwheel.errors import JaxwheelError

# 2: the manifest records provenance (git commit, dirty flag, version, config hash) and the
# program interface hash; format-1 artifacts (a static version string) must be re-exported.
ARTIFACT_FORMAT = 2
PROGRAMS = ("step", "pack")
MANIFEST = "manifest.json"
CHECKSUM = "CHECKSUM"
CACHE_DIR = "xla_cache"
# What the bridge reads of a manifest (its format's fields), with what each must be.
REQUIRED_FIELDS = {
    "files": (dict, "an object of file name -> sha256"),
    "control_rate_hz": ((int, float), "a number (Hz)"),
    "sdf_shape": (list, "[rows, cols]"),
    "controller": (dict, "the controller config"),
    "robot": (dict, "the robot parameters"),
}


class ArtifactError(JaxwheelError):
    """A deploy artifact is missing, corrupt, or does not match what the bridge expects."""


def sha256_file(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(out: str, data: bytes) -> None:
    with open(os.path.join(out, MANIFEST), "wb") as f:
        f.write(data)
    with open(os.path.join(out, CHECKSUM), "w") as f:
        f.write(hashlib.sha256(data).hexdigest() + "\n")


def read_manifest(path: str) -> dict:
    """Verified manifest of an artifact directory (checksums of the manifest and every file)."""
    mpath, cpath = os.path.join(path, MANIFEST), os.path.join(path, CHECKSUM)
    if not os.path.isdir(path):
        raise ArtifactError(f"{path}: artifact directory not found (run jaxwheel-export)")
    for p in (mpath, cpath):
        if not os.path.isfile(p):
            raise ArtifactError(f"{p}: missing from the artifact")
    with open(mpath, "rb") as f:
        data = f.read()
    with open(cpath) as f:
        expected = f.read().strip()
    if hashlib.sha256(data).hexdigest() != expected:
        raise ArtifactError(f"{mpath}: checksum mismatch with {CHECKSUM} (corrupt or edited)")
    try:
        manifest = json.loads(data)
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"{mpath}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{mpath}: not a JSON object; re-export it with jaxwheel-export")
    if manifest.get("format") != ARTIFACT_FORMAT:
        raise ArtifactError(f"{mpath}: format {manifest.get('format')!r}, this jaxwheel reads "
                            f"format {ARTIFACT_FORMAT}; re-export it with this jaxwheel")
    check_fields(manifest, mpath)
    for fname, digest in manifest["files"].items():
        fpath = os.path.join(path, fname)
        if not os.path.isfile(fpath):
            raise ArtifactError(f"{fpath}: missing from the artifact")
        if sha256_file(fpath) != digest:
            raise ArtifactError(f"{fpath}: checksum mismatch (corrupt or modified file)")
    missing = [p for p in PROGRAMS if f"{p}.jaxexport" not in manifest["files"]]
    # (Cache entries the bridge adds later are not listed and not checked: XLA keys them.)
    if missing:
        raise ArtifactError(f"{mpath}: programs {missing} not listed")
    return manifest


def check_fields(manifest: dict, mpath: str) -> None:
    """Every field the bridge reads is there, of its type (else one error naming the field)."""
    for name, (types, what) in REQUIRED_FIELDS.items():
        if name not in manifest:
            raise ArtifactError(f"{mpath}: field {name!r} missing (expected {what}); the "
                                "artifact is incomplete or edited: re-export it with jaxwheel-export")
        value = manifest[name]
        if not isinstance(value, types) or isinstance(value, bool):
            raise ArtifactError(f"{mpath}: field {name!r} must be {what}, got {value!r:.60}")
    shape = manifest["sdf_shape"]
    if len(shape) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in shape):
        raise ArtifactError(f"{mpath}: field 'sdf_shape' must be [rows, cols], got {shape!r:.60}")


def check_expectations(manifest: dict, path: str, control_rate_hz: float | None = None,
                       sdf_shape: tuple[int, int] | None = None) -> None:
    """Refuse an artifact exported for another control rate or map shape than the caller's."""
    mpath = os.path.join(path, MANIFEST)
    if control_rate_hz is not None and abs(manifest["control_rate_hz"] - control_rate_hz) > 1e-9:
        raise ArtifactError(f"{mpath}: exported for control_rate_hz={manifest['control_rate_hz']}, "
                            f"the bridge runs at {control_rate_hz}; re-export with "
                            f"control_rate_hz={control_rate_hz}")
    if sdf_shape is not None and list(sdf_shape) != list(manifest["sdf_shape"]):
        raise ArtifactError(f"{mpath}: exported for a map of {manifest['sdf_shape']} cells, the "
                            f"bridge's map has {list(sdf_shape)}; re-export with "
                            f"sdf_shape={list(sdf_shape)}")


def _same_commit(a: str, b: str) -> bool:
    """Equal commits; one may be the short prefix parsed from a version string."""
    return a.startswith(b) or b.startswith(a)


def provenance_warnings(exported: dict, running: dict) -> list[str]:
    """What differs between the code an artifact was exported from and the running code.

    ``exported`` is the manifest's ``provenance``, ``running`` :func:`jaxwheel.provenance.git_info`
    plus ``version``. Empty when both are the same clean commit.
    """
    e_commit, r_commit = exported.get("git_commit"), running.get("git_commit")
    e_name = f"{(e_commit or 'unknown')[:12]} (jaxwheel {exported.get('version')})"
    r_name = f"{(r_commit or 'unknown')[:12]} (jaxwheel {running.get('version')})"
    out = []
    if not e_commit or not r_commit:
        out.append(f"cannot tell whether the artifact's commit {e_name} is the running "
                   f"{r_name}")
    elif not _same_commit(e_commit, r_commit):
        out.append(f"exported from commit {e_name}, running commit {r_name}: the programs are "
                   "the exported commit's, the host-side logic (reference, recovery, safety "
                   "checks) the running one's; re-export to run a single commit")
    if exported.get("git_dirty"):
        out.append("exported from a tree with local changes: its programs match no commit")
    if running.get("git_dirty"):
        out.append("running from a tree with local changes")
    return out


class ChairGeometry(NamedTuple):
    """What the bridge's I/O threads need of the robot (odometry, LiDAR mount), from the
    manifest's robot parameters (the full ``WheelchairParams`` needs JAX's import)."""

    wheel_radius: float
    tread: float
    lidar_x: float
    lidar_y: float
    lidar_yaw: float
    # The footprint, for the self-filter of point clouds (WheelchairParams' defaults when an
    # older manifest lacks them).
    footprint_x_min: float = -0.25
    footprint_x_max: float = 0.735
    footprint_half_width: float = 0.277
    lidar_z: float = 0.8  # the mount's height (m): a planar scan's points for the localiser

    @classmethod
    def from_manifest(cls, manifest: dict, path: str = "") -> ChairGeometry:
        robot = manifest.get("robot") or {}
        defaults = cls._field_defaults
        try:
            return cls(*(float(robot[k] if k in robot or k not in defaults else defaults[k])
                         for k in cls._fields))
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"{os.path.join(path, MANIFEST)}: robot parameters incomplete "
                                f"({exc!r}; expected {list(cls._fields)})") from None
