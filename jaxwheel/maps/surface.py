"""Where a scan's returns are pushed into the surface they hit (MapperConfig.hit_offset_m).

One function for both scan-insertion backends, written over the array module (``numpy`` for
the numba ScanInserter, ``jax.numpy`` inside the JAX mapper's jit), so they compute the same
model: the push is along the surface normal estimated from the returns ``normal_beams`` beams
to either side (a neighbour counts if it is a return within ``normal_max_gap`` of this one;
one usable side gives a one-sided tangent), oriented away from the sensor; without a usable
neighbour it is along the beam.
"""

from __future__ import annotations


def push_directions(xp, points, dirs, is_return, k: int, max_gap):
    """Unit push directions (B, 2) for returns ``points`` (B, 2) on beams ``dirs`` (B, 2).

    ``is_return`` (B,) bool; ``k`` (static) the beam-index distance of the neighbours;
    ``max_gap`` the largest neighbour distance (same units as ``points``).
    """
    n_beams = points.shape[0]
    index = xp.arange(n_beams)

    def side(step):
        j = xp.clip(index + step, 0, n_beams - 1)
        gap = xp.sqrt(xp.sum((points[j] - points) ** 2, axis=-1))
        usable = is_return[j] & (j != index) & (gap <= max_gap)
        return xp.where(usable[:, None], points[j], points)

    tangent = side(k) - side(-k)
    normal = xp.stack([-tangent[:, 1], tangent[:, 0]], axis=-1)
    length = xp.sqrt(xp.sum(normal**2, axis=-1))
    have = length > 1e-6
    normal = normal / xp.where(have, length, 1.0)[:, None]
    away = xp.sum(normal * dirs, axis=-1) >= 0.0  # into the surface: away from the sensor
    normal = xp.where(away[:, None], normal, -normal)
    return xp.where(have[:, None], normal, dirs)
