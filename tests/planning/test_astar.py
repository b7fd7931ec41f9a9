"""A* optimality against an independent Dijkstra and against scikit-image's MCP_Geometric."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from skimage.graph import MCP_Geometric

from jaxwheel.planning import NoPathError, PlannerInputError, astar, astar_search, prepare_cost

NEIGHBOURS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def dijkstra(cost: np.ndarray, start, goal) -> float:
    """Plain-Python Dijkstra on the same move-cost model (inf if unreachable)."""
    rows, cols = cost.shape
    best = {tuple(start): 0.0}
    queue = [(0.0, tuple(start))]
    done = set()
    while queue:
        d, (r, c) = heapq.heappop(queue)
        if (r, c) in done:
            continue
        done.add((r, c))
        if (r, c) == tuple(goal):
            return d
        for dr, dc in NEIGHBOURS:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or not math.isfinite(cost[nr, nc]):
                continue
            step = math.hypot(dr, dc) * (cost[r, c] + cost[nr, nc]) / 2
            if d + step < best.get((nr, nc), math.inf):
                best[(nr, nc)] = d + step
                heapq.heappush(queue, (d + step, (nr, nc)))
    return math.inf


def path_cost(cost: np.ndarray, path: np.ndarray) -> float:
    steps = np.diff(path, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1), "consecutive cells must be 8-neighbours"
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    return float(np.sum(lengths * (cost[tuple(path[:-1].T)] + cost[tuple(path[1:].T)]) / 2))


def random_grid(rng: np.random.Generator, shape, obstacle_fraction: float) -> np.ndarray:
    cost = rng.uniform(0.2, 5.0, size=shape)
    cost[rng.random(shape) < obstacle_fraction] = np.inf
    return cost


def random_free_cell(rng: np.random.Generator, cost: np.ndarray) -> tuple[int, int]:
    free = np.argwhere(np.isfinite(cost))
    return tuple(int(v) for v in free[rng.integers(len(free))])


@pytest.mark.parametrize("heuristic", ["octile", "euclidean"])
@given(seed=st.integers(0, 2**32 - 1))
def test_cost_matches_dijkstra_on_random_grids(heuristic, seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 14)), int(rng.integers(1, 14)))
    cost = random_grid(rng, shape, obstacle_fraction=float(rng.uniform(0.0, 0.45)))
    if not np.isfinite(cost).any():
        cost[0, 0] = 1.0
    start, goal = random_free_cell(rng, cost), random_free_cell(rng, cost)
    expected = dijkstra(cost, start, goal)
    if math.isinf(expected):
        with pytest.raises(NoPathError):
            astar(cost, start, goal, heuristic)
        return
    path, total = astar(cost, start, goal, heuristic)
    assert path.dtype == np.int64 and path.ndim == 2 and path.shape[1] == 2
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert np.all(np.isfinite(cost[tuple(path.T)]))
    assert total == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert path_cost(cost, path) == pytest.approx(total, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("heuristic", ["octile", "euclidean"])
def test_uniform_cost_grids_with_tied_paths_are_optimal(heuristic):
    # Unit costs give many exactly tied f values: the regime of the tie quantisation.
    rng = np.random.default_rng(7)
    for _ in range(30):
        cost = np.ones((25, 25))
        cost[rng.random(cost.shape) < 0.3] = np.inf
        start, goal = random_free_cell(rng, cost), random_free_cell(rng, cost)
        expected = dijkstra(cost, start, goal)
        if math.isinf(expected):
            continue
        _, total = astar(cost, start, goal, heuristic)
        assert total == pytest.approx(expected, rel=1e-9)


def test_matches_mcp_geometric():
    rng = np.random.default_rng(3)
    for shape in [(40, 60), (80, 50), (64, 64)]:
        cost = random_grid(rng, shape, obstacle_fraction=0.2)
        for _ in range(3):
            start, goal = random_free_cell(rng, cost), random_free_cell(rng, cost)
            mcp = MCP_Geometric(cost, fully_connected=True)
            cumulative, _ = mcp.find_costs([start], [goal], find_all_ends=True)
            reference = cumulative[goal]
            if not np.isfinite(reference):
                with pytest.raises(NoPathError):
                    astar(cost, start, goal)
                continue
            _, total = astar(cost, start, goal)
            assert total == pytest.approx(reference, rel=1e-9)


def test_diagonal_between_two_lethal_cells_is_allowed():
    cost = np.array([[1.0, np.inf], [np.inf, 1.0]])
    path, total = astar(cost, (0, 0), (1, 1))
    assert path.tolist() == [[0, 0], [1, 1]]
    assert total == pytest.approx(math.sqrt(2))


def test_cost_includes_half_of_start_and_goal_cells():
    cost = np.array([[2.0, 4.0, 8.0]])
    path, total = astar(cost, (0, 0), (0, 2))
    assert path.tolist() == [[0, 0], [0, 1], [0, 2]]
    assert total == pytest.approx((2 + 4) / 2 + (4 + 8) / 2)


def test_start_equals_goal():
    path, total = astar(np.ones((3, 3)), (1, 1), (1, 1))
    assert path.tolist() == [[1, 1]] and total == 0.0


def test_prepared_grid_and_min_cost_give_the_same_path():
    rng = np.random.default_rng(11)
    cost = random_grid(rng, (50, 50), 0.15)
    start, goal = random_free_cell(rng, cost), random_free_cell(rng, cost)
    prepared, smallest = prepare_cost(cost)
    assert smallest == pytest.approx(np.min(cost))
    try:
        path_a, total_a = astar(cost, start, goal)
    except NoPathError:
        pytest.skip("drew an unreachable pair")
    path_b, total_b, expansions = astar_search(prepared, start, goal, min_cost=smallest)
    assert total_a == total_b and np.array_equal(path_a, path_b) and expansions >= 1


def test_octile_expands_no_more_than_euclidean_on_open_grid():
    cost = np.ones((200, 200))
    cost[50:150, 100] = np.inf
    _, t_oct, n_oct = astar_search(cost, (100, 10), (100, 190), "octile")
    _, t_euc, n_euc = astar_search(cost, (100, 10), (100, 190), "euclidean")
    assert t_oct == pytest.approx(t_euc, rel=1e-12)
    assert n_oct <= n_euc


def test_no_path_when_goal_is_walled_off():
    cost = np.ones((9, 9))
    cost[3:6, 3:6] = np.inf
    cost[4, 4] = 1.0
    with pytest.raises(NoPathError, match=r"goal cell \(4, 4\)"):
        astar(cost, (0, 0), (4, 4))


@pytest.mark.parametrize(
    ("start", "goal", "pattern"),
    [
        ((-1, 0), (2, 2), r"start cell \(-1, 0\) is outside the 4x5 grid"),
        ((0, 0), (4, 0), r"goal cell \(4, 0\) is outside"),
        ((1, 1), (2, 2), r"start cell \(1, 1\) is lethal"),
        ((0, 0), (1, 1), r"goal cell \(1, 1\) is lethal"),
    ],
)
def test_bad_endpoints_raise_no_path_error_naming_the_cell(start, goal, pattern):
    cost = np.ones((4, 5))
    cost[1, 1] = np.inf
    with pytest.raises(NoPathError, match=pattern):
        astar(cost, start, goal)


@pytest.mark.parametrize(
    ("cost", "pattern"),
    [
        (np.ones(5), "2-D"),
        (np.array([[1.0, np.nan]]), r"cell \(0, 1\) is nan"),
        (np.array([[1.0, 1.0], [-2.0, 1.0]]), r"cell \(1, 0\) is -2"),
    ],
)
def test_malformed_cost_grid(cost, pattern):
    with pytest.raises(PlannerInputError, match=pattern):
        astar(cost, (0, 0), (0, 0))


def test_bad_heuristic_and_cell():
    with pytest.raises(PlannerInputError, match="heuristic"):
        astar(np.ones((3, 3)), (0, 0), (2, 2), heuristic="manhattan")
    with pytest.raises(PlannerInputError, match="start"):
        astar(np.ones((3, 3)), (0.5, 0), (2, 2))


def test_matches_mcp_geometric_on_a_real_map(shared_maps):
    from jaxwheel.maps.io import load_map

    grid = load_map(shared_maps / "turtlebot3_world.yaml")
    cost = np.where(grid.data == 0, 1.0, np.inf)
    cost[grid.data == 0] += np.random.default_rng(5).uniform(0, 1, int((grid.data == 0).sum()))
    rng = np.random.default_rng(2)
    checked = 0
    while checked < 3:
        start, goal = random_free_cell(rng, cost), random_free_cell(rng, cost)
        cumulative, _ = MCP_Geometric(cost, fully_connected=True).find_costs(
            [start], [goal], find_all_ends=True)
        if not np.isfinite(cumulative[goal]) or start == goal:
            continue
        path, total = astar(cost, start, goal)
        assert total == pytest.approx(cumulative[goal], rel=1e-9)
        assert path_cost(cost, path) == pytest.approx(total, rel=1e-12)
        checked += 1
