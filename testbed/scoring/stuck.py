"""Stuck spells scored from the true paths: how long a robot with somewhere to go stayed put.

A spell is a run of consecutive steps in which a robot has a goal (its state is not idle) and
its true position stays within SPELL_RADIUS_M of where the run began; the spell's length is
the number of steps after the first. The robot's own 'stuck' events say when it noticed; this
says how long it really went nowhere, which is what a teammate waiting behind it pays for."""
from __future__ import annotations

import math
from collections.abc import Iterable

SPELL_RADIUS_M = 0.5   # about a body diameter: less net motion than this is going nowhere


class StuckSpells:
    """Fed once per step per robot; keeps each robot's current and longest spell."""

    def __init__(self, n_robots: int, radius_m: float = SPELL_RADIUS_M):
        self.radius = radius_m
        self.anchor: list[tuple[float, float] | None] = [None] * n_robots
        self.current = [0] * n_robots
        self.longest = [0] * n_robots
        self.longest_end = [-1] * n_robots   # the step the longest spell ended (or was last seen)

    def update(self, robot: int, step: int, xy: tuple[float, float], has_goal: bool) -> None:
        start = self.anchor[robot]
        if not has_goal:
            self.anchor[robot], self.current[robot] = None, 0
            return
        if start is None or math.dist(start, xy) >= self.radius:
            self.anchor[robot], self.current[robot] = (float(xy[0]), float(xy[1])), 0
            return
        self.current[robot] += 1
        if self.current[robot] > self.longest[robot]:
            self.longest[robot], self.longest_end[robot] = self.current[robot], step

    def metrics(self) -> dict:
        return {"longest_stuck_spell_steps": max(self.longest, default=0),
                "longest_stuck_spell_steps_by_robot": list(self.longest)}


def spells_from_rows(rows: Iterable[tuple[int, int, float, float, str]], n_robots: int,
                     radius_m: float = SPELL_RADIUS_M) -> StuckSpells:
    """The same figures from trace rows (step, robot, x_true, y_true, state) in step order."""
    s = StuckSpells(n_robots, radius_m)
    for step, robot, x, y, state in rows:
        s.update(int(robot), int(step), (x, y), state != "idle")
    return s
