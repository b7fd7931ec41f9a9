"""ROS map files: ``load_map`` / ``save_map`` with the semantics of Nav2's map_server (map_io.cpp).

A map is a YAML file plus an image (shared/docs/reference.md section 5). YAML fields: ``image``
(relative to the YAML's folder unless absolute), ``resolution`` (m/px, > 0), ``origin``
[x, y, yaw] of the lower-left pixel, ``negate`` (0/1 or bool), ``occupied_thresh`` and
``free_thresh`` (in [0, 1], free <= occupied) and optional ``mode``: ``trinary`` (default),
``scale`` or ``raw``. All of these but ``mode`` are required, as in Nav2.

Loading, per pixel (as Nav2 does it): ``shade`` = mean of the R, G, B channels over the image's
maximum value (grey images count as R = G = B; in trinary mode an alpha channel, 0 transparent,
is averaged in too), ``occ = shade`` if negate else ``1 - shade``, then

- trinary: ``occ > occupied_thresh`` -> 100, ``occ < free_thresh`` -> 0, else -1;
- scale: not fully opaque -> -1, then as trinary but values in between map linearly to
  ``rint(100 (occ - free) / (occupied - free))``;
- raw: ``round(255 shade)`` if it is in 0..100, else -1 (negate is ignored, as in Nav2).

The image's top row is the map's largest y, so rows are flipped: row 0 of the grid = smallest y.
ROS 1's map_server differs only in scale mode (``1 + 98 ratio``, unknown only when alpha is 0)
and in raw mode (it applies negate); Nav2's rules are the ones implemented here.

Saving writes what Nav2's map saver writes: trinary (default) as an 8-bit PGM P5 (or PNG) with
254 free (value <= rint(100 free_thresh)), 0 occupied (value >= rint(100 occupied_thresh)) and 205
for unknown and every value in between; scale as an RGBA PNG with grey (100 - value)/100 and
unknown transparent; raw as grey = value, 255 for unknown. Two deliberate differences, both so
that load -> save -> load is lossless: the default ``free_thresh`` written is 0.196 (ROS 1's map
saver value) rather than Nav2's 0.25, which would turn the unknown grey 205
(occ = 50/255 = 0.196) into free space on reload; and numbers are written in full precision
instead of Nav2's 3 significant digits, which would round origins such as -10.025. Lossless
round trips therefore hold for trinary grids with values in {-1, 0, 100} and for raw grids with
any values in {-1, 0..100}; trinary saving thresholds intermediate values as described above, and
scale mode quantises to 8 bits.

Images: PGM/PPM (P2, P3, P5, P6, any maxval up to 65535) are read by a small reader here, which
reports truncation exactly; PNG, BMP and other formats go through Pillow.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from jaxwheel.errors import JaxwheelError
from jaxwheel.maps.grid import OccupancyGrid

MAP_MODES = ("trinary", "scale", "raw")
IMAGE_FORMATS = ("pgm", "png")

# What Nav2's map saver writes in trinary mode.
SAVED_FREE = 254
SAVED_OCCUPIED = 0
SAVED_UNKNOWN = 205
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196  # keeps 205 unknown on reload (Nav2's 0.25 makes it free)


class MapError(JaxwheelError):
    """A map YAML or image is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class MapMetadata:
    """The validated contents of a map YAML file."""

    yaml_path: Path
    image_path: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"


# --------------------------------------------------------------------------------------------
# YAML


# PyYAML follows YAML 1.1, where "1e-3" (no dot) is a string; yaml-cpp, which map_server uses,
# reads it as a number. Accept such plain decimal literals as numbers too.
_DECIMAL = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _is_number(value: object) -> bool:
    if isinstance(value, str):
        return _DECIMAL.fullmatch(value.strip()) is not None
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(doc: dict, key: str, where: Path) -> float:
    if key not in doc:
        raise MapError(f"{where}: missing required field '{key}'")
    value = doc[key]
    if not _is_number(value):
        raise MapError(f"{where}: field '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise MapError(f"{where}: field '{key}' must be finite, got {value}")
    return value


def read_map_yaml(yaml_path: str | os.PathLike) -> MapMetadata:
    """Parse and validate a map_server YAML file (the image is not read)."""
    where = Path(yaml_path)
    if not where.is_file():
        raise MapError(f"{where}: map YAML file not found")
    try:
        text = where.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{where}: cannot read map YAML: {exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise MapError(f"{where}: invalid YAML{at}: {problem}") from None
    if not isinstance(doc, dict):
        raise MapError(f"{where}: expected a YAML mapping of map fields, got {type(doc).__name__}")

    if "image" not in doc:
        raise MapError(f"{where}: missing required field 'image'")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{where}: field 'image' must be a non-empty file name, got {image!r}")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = where.parent / image_path

    resolution = _number(doc, "resolution", where)
    if resolution <= 0:
        raise MapError(f"{where}: field 'resolution' must be > 0 m/px, got {resolution}")

    if "origin" not in doc:
        raise MapError(f"{where}: missing required field 'origin'")
    origin = doc["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(_is_number(v) and math.isfinite(float(v)) for v in origin)
    ):
        raise MapError(
            f"{where}: field 'origin' must be a list of 3 finite numbers [x, y, yaw], "
            f"got {origin!r}"
        )

    if "negate" not in doc:
        raise MapError(f"{where}: missing required field 'negate'")
    negate = doc["negate"]
    if isinstance(negate, bool):
        pass
    elif isinstance(negate, int) and negate in (0, 1):
        negate = bool(negate)
    else:
        raise MapError(f"{where}: field 'negate' must be 0, 1, true or false, got {negate!r}")

    occupied = _number(doc, "occupied_thresh", where)
    free = _number(doc, "free_thresh", where)
    for key, value in (("occupied_thresh", occupied), ("free_thresh", free)):
        if not 0.0 <= value <= 1.0:
            raise MapError(f"{where}: field '{key}' must be in [0, 1], got {value}")
    if free > occupied:
        raise MapError(f"{where}: free_thresh must be <= occupied_thresh, got {free} > {occupied}")

    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise MapError(f"{where}: field 'mode' must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    if mode == "scale" and free == occupied:
        raise MapError(f"{where}: scale mode needs free_thresh < occupied_thresh, both are {free}")

    return MapMetadata(
        yaml_path=where,
        image_path=image_path,
        resolution=resolution,
        origin=tuple(float(v) for v in origin),
        negate=negate,
        occupied_thresh=occupied,
        free_thresh=free,
        mode=mode,
    )


# --------------------------------------------------------------------------------------------
# Images


@dataclass(frozen=True)
class RasterImage:
    """Pixels in file order (row 0 = top): colour (H, W, 1 or 3), optional alpha (H, W)."""

    color: np.ndarray
    alpha: np.ndarray | None
    maxval: int


_NETPBM_CHANNELS = {b"P2": 1, b"P3": 3, b"P5": 1, b"P6": 3}
_WHITESPACE = b" \t\n\r\v\f"


def _netpbm_header(raw: bytes, path: Path) -> tuple[list[int], int]:
    """Width, height, maxval of a P2/P3/P5/P6 header and the offset just after it."""
    pos, values = 2, []
    while len(values) < 3:
        while pos < len(raw) and (raw[pos] in _WHITESPACE or raw[pos] == ord("#")):
            if raw[pos] == ord("#"):
                end = raw.find(b"\n", pos)
                pos = len(raw) if end < 0 else end + 1
            else:
                pos += 1
        start = pos
        while pos < len(raw) and raw[pos] not in _WHITESPACE and raw[pos] != ord("#"):
            pos += 1
        token = raw[start:pos]
        if not token:
            raise MapError(f"{path}: truncated PGM/PPM header")
        if not token.isdigit():
            raise MapError(f"{path}: malformed PGM/PPM header: {token[:20]!r} is not a number")
        values.append(int(token))
    if pos >= len(raw) or raw[pos] not in _WHITESPACE:
        raise MapError(f"{path}: truncated PGM/PPM header")
    return values, pos + 1  # exactly one whitespace byte separates header and raster


def _read_netpbm(raw: bytes, path: Path) -> RasterImage:
    magic = raw[:2]
    channels = _NETPBM_CHANNELS[magic]
    (width, height, maxval), offset = _netpbm_header(raw, path)
    if width <= 0 or height <= 0:
        raise MapError(f"{path}: image size must be positive, got {width} x {height}")
    if not 1 <= maxval <= 65535:
        raise MapError(f"{path}: PGM/PPM maxval must be in 1..65535, got {maxval}")
    count = width * height * channels
    if magic in (b"P5", b"P6"):
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        needed = count * dtype.itemsize
        if len(raw) - offset < needed:
            raise MapError(
                f"{path}: truncated image data: expected {needed} bytes for {width} x {height}, "
                f"found {len(raw) - offset}"
            )
        pixels = np.frombuffer(raw, dtype=dtype, count=count, offset=offset).astype(np.int64)
    else:
        body = re.sub(rb"#[^\n]*", b" ", raw[offset - 1 :])
        tokens = body.split()
        if len(tokens) < count:
            raise MapError(
                f"{path}: truncated image data: expected {count} values for {width} x {height}, "
                f"found {len(tokens)}"
            )
        try:
            pixels = np.array([int(t) for t in tokens[:count]], dtype=np.int64)
        except ValueError:
            raise MapError(f"{path}: malformed plain PGM/PPM data (non-integer value)") from None
    if pixels.size and pixels.max() > maxval:
        raise MapError(f"{path}: pixel value {int(pixels.max())} exceeds maxval {maxval}")
    return RasterImage(pixels.reshape(height, width, channels), None, maxval)


def _read_with_pillow(path: Path) -> RasterImage:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            img.load()
            mode = img.mode
            if mode.startswith("I"):  # 16-bit grey (Pillow opens it as I;16 or I)
                arr = np.asarray(img).astype(np.int64)
                if arr.size and (arr.min() < 0 or arr.max() > 65535):
                    raise MapError(f"{path}: grey values outside 0..65535 are not supported")
                return RasterImage(arr[..., None], None, 65535)
            if mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
            elif mode == "PA":
                img = img.convert("RGBA")
            elif mode not in ("L", "LA", "RGB", "RGBA"):
                img = img.convert("RGB")
            arr = np.asarray(img).astype(np.int64)
            mode = img.mode
    except Image.DecompressionBombError as exc:
        raise MapError(f"{path}: image too large for Pillow's safety limit: {exc}") from None
    except UnidentifiedImageError:
        raise MapError(f"{path}: not a readable image (unknown or corrupt format)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise MapError(f"{path}: unreadable or truncated image: {exc}") from None
    if arr.ndim == 2:
        arr = arr[..., None]
    if mode in ("LA", "RGBA"):
        return RasterImage(arr[..., :-1], arr[..., -1], 255)
    return RasterImage(arr, None, 255)


def read_image(path: str | os.PathLike) -> RasterImage:
    """Read a map image (PGM/PPM here, other formats through Pillow)."""
    path = Path(path)
    if not path.is_file():
        raise MapError(f"{path}: map image not found")
    try:
        with open(path, "rb") as fh:
            head = fh.read(2)
            if head in _NETPBM_CHANNELS:
                return _read_netpbm(head + fh.read(), path)
    except OSError as exc:
        raise MapError(f"{path}: cannot read map image: {exc}") from None
    return _read_with_pillow(path)


def image_to_occupancy(image: RasterImage, meta: MapMetadata) -> np.ndarray:
    """Occupancy values (int8, file row order) of an image under a map's YAML settings."""
    color = image.color.astype(np.float64)
    rgb_sum = color.sum(axis=-1) * (3.0 / color.shape[-1])  # grey counts as R = G = B
    if meta.mode == "trinary" and image.alpha is not None:
        shade = (rgb_sum + image.alpha) / 4.0 / image.maxval
    else:
        shade = rgb_sum / 3.0 / image.maxval
    occ = shade if meta.negate else 1.0 - shade

    out = np.full(shade.shape, -1, dtype=np.int8)
    if meta.mode == "raw":
        value = np.floor(shade * 255.0 + 0.5)  # std::round of a non-negative number
        known = (value >= 0) & (value <= 100)
        out[known] = value[known].astype(np.int8)
        return out
    occupied = occ > meta.occupied_thresh
    free = ~occupied & (occ < meta.free_thresh)
    out[occupied] = 100
    out[free] = 0
    if meta.mode == "scale":
        between = ~occupied & ~free
        ratio = (occ - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh)
        out[between] = np.rint(ratio[between] * 100.0).astype(np.int8)
        if image.alpha is not None:
            out[image.alpha != image.maxval] = -1
    return out


def load_map(yaml_path: str | os.PathLike) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + image) as an OccupancyGrid (row 0 = smallest y)."""
    meta = read_map_yaml(yaml_path)
    image = read_image(meta.image_path)
    data = image_to_occupancy(image, meta)[::-1]
    return OccupancyGrid(np.ascontiguousarray(data), meta.resolution, meta.origin)


# --------------------------------------------------------------------------------------------
# Saving


def occupancy_to_pixels(
    data: np.ndarray, mode: str, occupied_thresh: float, free_thresh: float
) -> tuple[np.ndarray, np.ndarray | None]:
    """8-bit grey pixels (and alpha for scale mode) in grid row order, as Nav2's saver makes."""
    data = np.asarray(data).astype(np.int16)
    unknown = (data < 0) | (data > 100)
    if mode == "trinary":
        free_int = int(np.rint(free_thresh * 100.0))
        occupied_int = int(np.rint(occupied_thresh * 100.0))
        grey = np.full(data.shape, SAVED_UNKNOWN, dtype=np.uint8)
        grey[~unknown & (data <= free_int)] = SAVED_FREE
        grey[~unknown & (data > free_int) & (data >= occupied_int)] = SAVED_OCCUPIED
        return grey, None
    if mode == "scale":
        grey = np.rint(255.0 * (100.0 - np.clip(data, 0, 100)) / 100.0).astype(np.uint8)
        grey[unknown] = 128
        alpha = np.where(unknown, 0, 255).astype(np.uint8)
        return grey, alpha
    grey = np.where(unknown, 255, np.clip(data, 0, 100)).astype(np.uint8)
    return grey, None


def _format_float(value: float) -> str:
    """Shortest round-trip repr, with a dot in the mantissa so YAML 1.1 readers see a float."""
    text = repr(float(value))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def save_map(
    grid: OccupancyGrid,
    yaml_path: str | os.PathLike,
    image_format: str = "pgm",
    mode: str = "trinary",
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
) -> Path:
    """Write ``grid`` as a map_server map: ``yaml_path`` plus an image beside it.

    The image is named after the YAML file with the extension ``image_format`` (``pgm`` or
    ``png``; scale mode needs ``png`` for its transparency). Returns the YAML path.
    """
    yaml_path = Path(yaml_path)
    fmt = str(image_format).lower()
    if fmt not in IMAGE_FORMATS:
        raise MapError(
            f"{yaml_path}: image_format must be one of {', '.join(IMAGE_FORMATS)}, "
            f"got {image_format!r}"
        )
    if mode not in MAP_MODES:
        raise MapError(f"{yaml_path}: mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    if mode == "scale" and fmt != "png":
        raise MapError(f"{yaml_path}: scale mode stores unknown cells as transparency: use png")
    for key, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not (_is_number(value) and 0.0 <= value <= 1.0):
            raise MapError(f"{yaml_path}: {key} must be a number in [0, 1], got {value!r}")
    if free_thresh >= occupied_thresh:
        raise MapError(
            f"{yaml_path}: free_thresh must be < occupied_thresh, got "
            f"{free_thresh} >= {occupied_thresh}"
        )
    if not isinstance(grid, OccupancyGrid):
        raise MapError(f"{yaml_path}: expected an OccupancyGrid, got {type(grid).__name__}")

    if mode == "trinary":
        # The saved greys must load back to what they stand for under the thresholds written.
        meta = MapMetadata(
            yaml_path,
            yaml_path,
            1.0,
            (0.0, 0.0, 0.0),
            False,
            float(occupied_thresh),
            float(free_thresh),
            "trinary",
        )
        probe = RasterImage(
            np.array([[[SAVED_FREE], [SAVED_OCCUPIED], [SAVED_UNKNOWN]]]), None, 255
        )
        if image_to_occupancy(probe, meta).ravel().tolist() != [0, 100, -1]:
            warnings.warn(
                f"{yaml_path}: with free_thresh={free_thresh}, occupied_thresh={occupied_thresh} "
                f"the saved greys 254/0/205 do not reload as free/occupied/unknown",
                stacklevel=2,
            )

    grey, alpha = occupancy_to_pixels(grid.data, mode, occupied_thresh, free_thresh)
    grey, alpha = grey[::-1], (None if alpha is None else alpha[::-1])  # top row = largest y
    image_path = yaml_path.with_suffix("." + fmt)
    if image_path == yaml_path:
        raise MapError(f"{yaml_path}: the YAML path must not end in .{fmt} (the image's name)")
    try:
        yaml_path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "pgm":
            height, width = grey.shape
            with open(image_path, "wb") as fh:
                fh.write(f"P5\n{width} {height}\n255\n".encode("ascii"))
                fh.write(np.ascontiguousarray(grey).tobytes())
        else:
            from PIL import Image

            if alpha is None:
                Image.fromarray(np.ascontiguousarray(grey), mode="L").save(image_path)
            else:
                rgba = np.stack([grey, grey, grey, alpha], axis=-1)
                Image.fromarray(np.ascontiguousarray(rgba), mode="RGBA").save(image_path)
        x, y, yaw = grid.origin
        yaml_path.write_text(
            f"image: {image_path.name}\n"
            f"mode: {mode}\n"
            f"resolution: {_format_float(grid.resolution)}\n"
            f"origin: [{_format_float(x)}, {_format_float(y)}, {_format_float(yaw)}]\n"
            f"negate: 0\n"
            f"occupied_thresh: {_format_float(occupied_thresh)}\n"
            f"free_thresh: {_format_float(free_thresh)}\n"
        )
    except OSError as exc:
        raise MapError(f"{yaml_path}: cannot write map: {exc}") from None
    return yaml_path
