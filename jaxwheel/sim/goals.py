"""The goal sequence of an episode and what the loop tracks about the goal being pursued.

Everything that belongs to one goal lives in a :class:`GoalPursuit`, and a goal change (reached
or skipped) replaces it with a fresh one in :meth:`GoalSequence.advance`: no per-goal field can
be left over from the previous goal. (The loop used to reset the fields by hand in two places,
and the two copies had drifted apart: ``no_path_since`` was reset on a skip but not when a goal
was reached.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class GoalPursuit:
    """The loop's state for one goal: its path, the timers of its give-up rules, its recoveries."""

    goal: np.ndarray  # the pose to reach: the user's goal, or where the planner moved it
    progress_ref: tuple[float, np.ndarray]  # (t, true pose) of the stall watchdog's last progress
    path: Any = None  # the planner's Path being driven (None: no path)
    path_poses: np.ndarray | None = None  # its (P, 3) poses
    need_plan: bool = True  # plan at the next replan stage whatever the policy says
    approach_active: bool = False  # the path ends with a heading-aware manoeuvre
    keeping: bool = False  # replans found no manoeuvre; the current one is kept
    no_path_since: float | None = None  # first failed plan since the last path (no_path_timeout_s)
    no_path_msg: str = ""  # the planner's reason
    verdict: str = ""  # the planner's passability verdict (a passage too narrow): give up now
    recoveries: int = 0  # controller safe stops answered by re-sending the goal
    hold_since: float | None = None  # since when the chair is within the goal tolerance

    def adopt(self, path: Any) -> None:
        """Drive ``path`` from now on (a successful plan)."""
        self.path = path
        self.path_poses = np.asarray(path.poses, dtype=float)
        self.keeping = False
        self.no_path_since = None
        self.verdict = ""

    def clear_path(self, t: float, why: str) -> None:
        """The plan failed: stop driving, and time how long there has been no path."""
        self.path = None
        self.path_poses = None
        self.no_path_msg = why
        self.no_path_since = t if self.no_path_since is None else self.no_path_since


@dataclass
class GoalSequence:
    """The user's goals in order, which one is pursued, and which were skipped."""

    goals: np.ndarray  # (G, 3)
    pursuit: GoalPursuit
    index: int = 0  # the goal being pursued; len(goals) once the last one is reached
    skipped: list[int] = field(default_factory=list)

    @classmethod
    def start(cls, goals: np.ndarray, t: float, pose: np.ndarray) -> GoalSequence:
        goals = np.asarray(goals, dtype=float).reshape(-1, 3)
        return cls(goals, GoalPursuit(goals[0], (t, pose.copy())))

    @property
    def target(self) -> np.ndarray:
        """The user's pose of the goal being pursued (what the planner is asked for)."""
        return self.goals[self.index]

    @property
    def finished(self) -> bool:
        return self.index >= len(self.goals)

    @property
    def has_next(self) -> bool:
        return self.index < len(self.goals) - 1

    @property
    def reached(self) -> int:
        return self.index - len(self.skipped)

    def advance(self, t: float, pose: np.ndarray, *, skip: bool = False) -> bool:
        """The one goal change: the current goal is reached (or, with ``skip``, given up); pursue
        the next one with a fresh :class:`GoalPursuit` (new path needed, no path timer, no
        recoveries, stall watchdog restarted at ``pose``). False when no goal is left."""
        if skip:
            self.skipped.append(self.index)
        self.index += 1
        if self.finished:
            return False
        self.pursuit = GoalPursuit(self.goals[self.index], (t, pose.copy()))
        return True
