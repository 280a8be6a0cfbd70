"""Colours the recordings and the videos share (RGB, 0-255)."""
from __future__ import annotations

from testbed.types import Status

STATUS_COLOURS = {   # object table entries, by status
    int(Status.UNASSIGNED): (200, 200, 200), int(Status.CLAIMED): (255, 165, 0),
    int(Status.CARRIED): (220, 40, 220), int(Status.DELIVERED): (40, 200, 60),
}
ROBOT_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                 (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
MODEL_COLOUR = (90, 90, 155)   # the user's world.models


def robot_colour(i: int) -> tuple[int, int, int]:
    return ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
