"""Where the chair is on a planned path's manoeuvres (the simulator's and the bridge's replan
rule): jaxwheel.planning.path.progress_index / driven_manoeuvre, on hand-made paths."""

from __future__ import annotations

import numpy as np

from jaxwheel.planning.path import Path, driven_manoeuvre, has_manoeuvre, progress_index


def _line(x0, x1, n, theta=0.0):
    x = np.linspace(x0, x1, n)
    return np.stack([x, np.zeros(n), np.full(n, theta)], 1)


def turning_path(**fields) -> Path:
    """Straight to (1, 0), a turn in place there to pi/2 (poses 10-14, the position repeated),
    then north; ``fields``: approach_start / passages."""
    head = _line(0.0, 1.0, 10)  # 0..9, ends at (1, 0) heading 0
    turn = np.stack([np.ones(5), np.zeros(5), np.linspace(0.3, np.pi / 2, 5)], 1)  # 10..14
    north = np.stack([np.ones(10), np.linspace(0.1, 1.0, 10), np.full(10, np.pi / 2)], 1)
    poses = np.concatenate([head, turn, north])
    return Path(poses=poses, cost=0.0, cells=np.zeros((2, 2), int), **fields)


def test_an_in_place_turn_is_told_apart_by_heading():
    path = turning_path()
    assert progress_index(path.poses, (1.0, 0.0, 0.0)) == 9  # not turned yet: the head's end
    assert progress_index(path.poses, (1.0, 0.01, 0.9)) == 12  # part-way (headings 0.3-1.57)
    assert progress_index(path.poses, (1.0, 0.0, np.pi / 2 + 2 * np.pi)) == 14
    assert progress_index(path.poses, (1.0, 0.0)) == 9  # position only: the earliest


def test_a_manoeuvre_starting_with_an_in_place_turn_is_being_driven():
    # The final approach begins with the turn (the regression: the chair turning there was
    # matched to the head's last pose, at the same position, and replanned on the clock).
    approach = turning_path(approach_start=10)
    assert driven_manoeuvre(approach, (1.0, 0.0, 0.6)) == "approach"
    assert driven_manoeuvre(approach, (1.0, 0.0, 0.0)) == ""
    passage = turning_path(passages=((10, 19),))
    assert driven_manoeuvre(passage, (1.0, 0.0, 0.6)) == "passage"
    assert driven_manoeuvre(passage, (1.0, 0.55, np.pi / 2)) == "passage"
    assert driven_manoeuvre(passage, (1.0, 0.9, np.pi / 2)) == ""  # left behind
    assert driven_manoeuvre(passage, (0.5, 0.0, 0.0)) == ""  # not reached yet


def test_an_approach_ending_a_passage_counts_as_the_approach():
    # The passage search reaching the goal is the final approach too (plan() sets both).
    path = turning_path(passages=((10, 24),), approach_start=10)
    assert driven_manoeuvre(path, (1.0, 0.5, np.pi / 2)) == "approach"
    assert has_manoeuvre(path, "approach") and has_manoeuvre(path, "passage")
    assert not has_manoeuvre(turning_path(), "passage")
