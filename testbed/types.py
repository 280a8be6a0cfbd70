"""Small value types shared across modules."""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Status(IntEnum):
    """Object status; merges take the maximum, so statuses never go backwards."""
    UNASSIGNED = 0
    CLAIMED = 1
    CARRIED = 2
    DELIVERED = 3


@dataclass
class Entity:
    """Object semantics s_k = (id, label, p, theta, sigma, status) in the holder's frame."""
    id: int                 # team-unique: (robot_id << 16) | local track id of the discoverer
    label: str
    x: float
    y: float
    z: float
    theta: float
    sigma: float            # position standard deviation [m]; confidence = 1 / sigma^2
    status: Status = Status.UNASSIGNED
    claimer: int = -1       # robot id holding the claim, -1 none
    stamp: float = 0.0      # time of the last update [s]
