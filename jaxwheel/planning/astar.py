"""Optimal 8-connected A* on a grid of per-cell traversal costs, compiled with numba.

Cost model (scikit-image ``MCP_Geometric(fully_connected=True)``, so results can be checked
against it): a move between neighbouring cells a and b costs ``length * (cost[a] + cost[b]) / 2``
with length 1 (edge) or sqrt 2 (diagonal); a cell with ``np.inf`` cost is lethal; a diagonal move
is allowed whenever both of its end cells are finite (inflation keeps real paths off corners). The
path cost is the sum of its move costs, so it holds half of the start and goal cells' costs.

The heuristic is the paper's Euclidean distance (eq. 3) or the tighter octile distance, both in
cells and scaled by the smallest cell cost on the grid: each is admissible and consistent for this
cost model, so the first time the goal leaves the open list its cost is optimal (to within
``TIE_RTOL`` relative, see below; a node whose g still improves after expansion is reopened, so
rounding cannot make the heuristic inconsistent).

Inner loop: flat cell indices, one binary heap (:mod:`jaxwheel.planning.heap`: keys f, ties g,
items cell) with lazy deletion (stale entries are skipped on pop), ties in f broken toward larger
g (deeper nodes, so a near-exact heuristic goes straight to the goal). f is quantised to buckets
of width ``TIE_RTOL * h(start)`` before comparison: on uniform costs the octile heuristic is exact
on open ground and thousands of f values tie in exact arithmetic but differ by rounding noise,
which would then decide the order instead of g. Quantising cut the octile expansions on Nav2's
100 m maps about 100x (measured on 10 pairs of the 10 % map: median ~3.6k instead of
~100k-300k), which makes octile 4-12x faster than euclidean there. Working arrays are
``np.empty``/``np.zeros``, so only the memory pages the search touches are ever written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from jaxwheel import numba_cache  # noqa: F401  (kernels cached by source tree)
from jaxwheel.errors import JaxwheelError
from jaxwheel.planning.heap import heap_grown, heap_pop, heap_push

HEURISTICS = ("octile", "euclidean")
DEFAULT_HEURISTIC = "octile"  # 4-12x faster than euclidean (experiments/benchmarks/astar.py)

_SQRT2 = math.sqrt(2.0)
# 8-neighbourhood: row offset, column offset, move length in cells.
_D_ROW = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_D_COL = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
_LENGTH = np.array([_SQRT2, 1.0, _SQRT2, 1.0, 1.0, _SQRT2, 1.0, _SQRT2], dtype=np.float64)
_INITIAL_HEAP = 4096
TIE_RTOL = 1e-10  # see _astar_kernel: returned cost <= optimum * (1 + TIE_RTOL)


class NoPathError(JaxwheelError):
    """No collision-free path exists (or start/goal is outside the grid or lethal)."""


class PlannerInputError(JaxwheelError, ValueError):
    """Malformed planner input: a cost grid that is not 2-D or holds NaN/negative costs, a bad
    cell, pose or heuristic name."""


@numba.njit(cache=True, nogil=True, inline="always")
def _heuristic(row, col, goal_row, goal_col, octile, scale):  # pragma: no cover - compiled
    d_row = abs(row - goal_row)
    d_col = abs(col - goal_col)
    if octile:
        lo = min(d_row, d_col)
        return scale * ((d_row + d_col) + (_SQRT2 - 2.0) * lo)
    return scale * math.sqrt(d_row * d_row + d_col * d_col)


@numba.njit(cache=True, nogil=True)
def _astar_kernel(cost_flat, rows, cols, start, goal, octile, h_scale, tie_rtol):  # pragma: no cover
    """Returns (goal cost or inf, flat path cells goal..start, number of expansions).

    Heap keys are f quantised to buckets of width ``tie_rtol * h(start)``: f values that are equal
    in exact arithmetic but differ by rounding share a bucket, where larger g wins. Without this,
    rounding noise decides among the many exactly tied f of an octile search on uniform costs (100x
    more expansions on the Nav2 maps). The goal can leave the heap with a cost at most one bucket
    width above the optimum.
    """
    n = rows * cols
    g_score = np.empty(n, dtype=np.float64)  # valid where seen != 0
    parent = np.empty(n, dtype=np.int32)
    seen = np.zeros(n, dtype=np.uint8)
    heap_f = np.empty(_INITIAL_HEAP, dtype=np.float64)  # keys: f, quantised (see below)
    heap_g = np.empty(_INITIAL_HEAP, dtype=np.float64)  # ties: g, larger first
    heap_cell = np.empty(_INITIAL_HEAP, dtype=np.int32)

    goal_row = goal // cols
    goal_col = goal - goal_row * cols
    start_row = start // cols
    g_score[start] = 0.0
    parent[start] = -1
    seen[start] = 1
    h_start = _heuristic(start_row, start - start_row * cols, goal_row, goal_col, octile, h_scale)
    width = tie_rtol * h_start
    inv_width = 1.0 / width if width > 0.0 else 0.0
    f_start = math.floor(h_start * inv_width) if inv_width > 0.0 else h_start
    size = heap_push(heap_f, heap_g, heap_cell, 0, f_start, 0.0, start)
    expansions = 0
    found = False

    while size > 0:
        _, g_here, cell, size = heap_pop(heap_f, heap_g, heap_cell, size)
        if g_here > g_score[cell]:
            continue  # stale entry: a cheaper one was pushed later
        if cell == goal:
            found = True
            break
        expansions += 1
        row = cell // cols
        col = cell - row * cols
        half_here = 0.5 * cost_flat[cell]
        for k in range(8):
            nrow = row + _D_ROW[k]
            ncol = col + _D_COL[k]
            if nrow < 0 or nrow >= rows or ncol < 0 or ncol >= cols:
                continue
            nb = nrow * cols + ncol
            c_nb = cost_flat[nb]
            if c_nb == np.inf:
                continue
            g_new = g_here + _LENGTH[k] * (half_here + 0.5 * c_nb)
            if seen[nb] != 0 and g_new >= g_score[nb]:
                continue
            seen[nb] = 1
            g_score[nb] = g_new
            parent[nb] = cell
            f_new = g_new + _heuristic(nrow, ncol, goal_row, goal_col, octile, h_scale)
            if inv_width > 0.0:
                f_new = math.floor(f_new * inv_width)
            if size == heap_f.shape[0]:
                heap_f, heap_g, heap_cell = heap_grown(heap_f, heap_g, heap_cell, size)
            size = heap_push(heap_f, heap_g, heap_cell, size, f_new, g_new, nb)

    if not found:
        return np.inf, np.empty(0, dtype=np.int64), expansions
    length = 1
    cell = goal
    while parent[cell] >= 0:
        cell = parent[cell]
        length += 1
    cells = np.empty(length, dtype=np.int64)
    cell = goal
    for i in range(length):
        cells[i] = cell
        cell = parent[cell]
    return g_score[goal], cells, expansions


def _as_cell(value: Sequence[int], name: str) -> tuple[int, int]:
    arr = np.asarray(value)
    if arr.shape != (2,) or not (np.issubdtype(arr.dtype, np.integer) or (
            np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr)))):
        raise PlannerInputError(f"{name}: expected a (row, col) pair of integers, got {value!r}")
    return int(arr[0]), int(arr[1])


def _check_endpoint(cost: np.ndarray, cell: tuple[int, int], name: str) -> int:
    rows, cols = cost.shape
    r, c = cell
    if not (0 <= r < rows and 0 <= c < cols):
        raise NoPathError(f"{name} cell {cell} is outside the {rows}x{cols} grid")
    if not np.isfinite(cost[r, c]):
        raise NoPathError(f"{name} cell {cell} is lethal (cost {cost[r, c]})")
    return r * cols + c


def prepare_cost(cost: np.ndarray) -> tuple[np.ndarray, float]:
    """Validate a traversal cost grid; return it as C-contiguous float64 and its smallest finite cost.

    Call once per grid and pass both to :func:`astar` (``min_cost=``) to plan many times on it.
    """
    arr = np.ascontiguousarray(cost, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise PlannerInputError(f"cost: expected a non-empty 2-D array, got shape {arr.shape}")
    smallest = float(arr.min())  # NaN propagates; inf only if every cell is lethal
    if not smallest >= 0.0:
        bad = np.argwhere(~(arr >= 0.0))[0]
        raise PlannerInputError(f"cost: cell ({bad[0]}, {bad[1]}) is {arr[tuple(bad)]}; costs must be "
                            "finite >= 0 or np.inf (lethal)")
    return arr, smallest


def astar_search(
    cost: np.ndarray,
    start: Sequence[int],
    goal: Sequence[int],
    heuristic: str = DEFAULT_HEURISTIC,
    min_cost: float | None = None,
) -> tuple[np.ndarray, float, int]:
    """:func:`astar` that also returns the number of expanded cells."""
    if heuristic not in HEURISTICS:
        raise PlannerInputError(f"heuristic: expected one of {HEURISTICS}, got {heuristic!r}")
    if min_cost is None:
        cost, min_cost = prepare_cost(cost)
    else:
        cost = np.ascontiguousarray(cost, dtype=np.float64)
        if cost.ndim != 2:
            raise PlannerInputError(f"cost: expected a 2-D array, got shape {cost.shape}")
        if not (min_cost >= 0.0):
            raise PlannerInputError(f"min_cost: must be >= 0, got {min_cost}")
    start_rc = _as_cell(start, "start")
    goal_rc = _as_cell(goal, "goal")
    start_flat = _check_endpoint(cost, start_rc, "start")
    goal_flat = _check_endpoint(cost, goal_rc, "goal")
    rows, cols = cost.shape
    total, cells, expansions = _astar_kernel(
        cost.reshape(-1), rows, cols, start_flat, goal_flat, heuristic == "octile",
        float(min_cost) if np.isfinite(min_cost) else 0.0, TIE_RTOL)
    if not np.isfinite(total):
        raise NoPathError(
            f"no path from start cell {start_rc} to goal cell {goal_rc}: the goal is not "
            f"reachable through finite-cost cells ({expansions} cells explored)")
    path = np.stack(np.divmod(cells[::-1], cols), axis=-1).astype(np.int64)
    return path, float(total), int(expansions)


def astar(
    cost: np.ndarray,
    start: Sequence[int],
    goal: Sequence[int],
    heuristic: str = DEFAULT_HEURISTIC,
    min_cost: float | None = None,
) -> tuple[np.ndarray, float]:
    """Optimal 8-connected path on a traversal-cost grid.

    Args:
        cost: (H, W) per-cell traversal costs >= 0; ``np.inf`` marks lethal cells.
        start, goal: (row, col) cells.
        heuristic: ``"octile"`` (default, tighter) or ``"euclidean"`` (paper eq. 3); both scaled by
            the smallest cell cost, hence admissible and consistent.
        min_cost: a lower bound on every finite cell cost (e.g. from :func:`prepare_cost`); skips
            the scan of the grid when planning repeatedly on the same costs. Must not exceed the
            true minimum or optimality is lost.

    Returns:
        ``(path, total_cost)``: ``path`` is an (M, 2) int64 array of (row, col) from start to goal
        inclusive; ``total_cost`` the sum of the move costs.

    Raises:
        NoPathError: no path exists, or start/goal is outside the grid or on a lethal cell.
        PlannerInputError: the grid is not 2-D or holds NaN or negative costs; bad heuristic name.
    """
    path, total, _ = astar_search(cost, start, goal, heuristic, min_cost)
    return path, total
