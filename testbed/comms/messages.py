"""What robots say to each other: plain dataclasses, one per message kind.

The bits on the wire are the codec's job (codec.py); these classes only hold values. Every
message but a Fragment starts with a Header. Equality compares numpy arrays by shape, dtype
and value, so a decoded message can be compared with `==` to another decoded message.

Frames: everything a robot sends is in its own *estimated* world frame; the header pose is
the sender's estimate of itself in that frame, which receivers use to align.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from testbed.types import Entity, Status

FORMAT_VERSION = 3   # 2: the header carries the sender's position-fix shift; 3: a compact header
                     # (stamp in ms, covariance in float16) and filtered mask and anchor sections
FIX_SHIFT_WRAP_M = 65.536   # the header's fix shift travels modulo this (int16 millimetres)


class _ArrayEq:
    """Field-wise equality that understands numpy arrays (dataclass eq does not)."""

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
                    return False
                if a.shape != b.shape or a.dtype != b.dtype or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None


def _zero_cov() -> np.ndarray:
    return np.zeros((3, 3))


@dataclass(eq=False)
class Header(_ArrayEq):
    """Who sent it, when, and where the sender believes it is (x, y, theta) with covariance.

    fix_x, fix_y: the sum of the position fixes the sender's pose has taken so far [m]
    (scene/relocalize.py), so that a receiver can move what the sender placed before a fix
    (SharedScene.teammate_header). A receiver uses only its change between two headers, so it
    travels modulo 65.536 m.

    On the wire: robot id u8, sequence u32, stamp u32 in milliseconds, pose float32 x3,
    covariance as its float16 upper triangle (6 values, saturating at +-65504; the decoded
    matrix is symmetric), fix shift int16 x2 in millimetres, wrapped: 37 bytes."""
    robot_id: int
    seq: int
    stamp: float
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    cov: np.ndarray = field(default_factory=_zero_cov)
    fix_x: float = 0.0
    fix_y: float = 0.0
    version: int = FORMAT_VERSION


@dataclass(eq=False)
class EdgeMask(_ArrayEq):
    """Structural semantics: a bird's-eye 1-bit edge mask (row i, column j) on a grid of
    cell_m cells whose (0, 0) corner sits at (origin_x, origin_y) rotated by yaw, all in the
    sender's estimated frame."""
    mask: np.ndarray            # bool (H, W)
    cell_m: float
    origin_x: float = 0.0
    origin_y: float = 0.0
    yaw: float = 0.0


@dataclass(eq=False)
class Anchors(_ArrayEq):
    """Geometric semantics: sparse 3D anchors with confidences in [0, 1].

    Positions are sent on a grid of step_m relative to a per-message origin, with xy_bits for
    x and y, z_bits for z and conf_bits for the confidence (16/12/4 = 48 bits per anchor)."""
    points: np.ndarray          # float (N, 3), sender's estimated world frame [m]
    conf: np.ndarray            # float (N,) in [0, 1]
    step_m: float = 0.01
    xy_bits: int = 16
    z_bits: int = 12
    conf_bits: int = 4


@dataclass(eq=False)
class SemanticUpdate(_ArrayEq):
    """M = {header, E, P_sparse, O}; any section may be left out (None / empty list)."""
    header: Header
    edges: EdgeMask | None = None
    anchors: Anchors | None = None
    objects: list[Entity] = field(default_factory=list)


@dataclass(eq=False)
class Claim(_ArrayEq):
    """Allocation: claimer says it takes entity_id at cost; stamp breaks ties."""
    header: Header
    entity_id: int
    claimer: int
    stamp: float
    cost: float


@dataclass(eq=False)
class StatusChange(_ArrayEq):
    """An entity moved up the status order (carried, delivered, ...), with where it is."""
    header: Header
    entity_id: int
    status: Status
    robot_id: int               # the holder (claimer or carrier); -1 when released
    stamp: float
    x: float
    y: float
    z: float
    label: str = ""             # lets a receiver that never saw the entity create it
    absent: bool = False        # the holder looked where it should be and it is not there


@dataclass(eq=False)
class Heartbeat(_ArrayEq):
    """I am alive, here (header pose), busy or not, after this target / towards this goal,
    carrying that target or not (teammates then match a box seen on me to it)."""
    header: Header
    busy: bool = False
    target: int = -1            # entity id pursued, -1 none
    goal: tuple[float, float] | None = None   # exploration goal (x, y), if any
    carrying: bool = False      # the target rides on me


@dataclass(eq=False)
class RawPayload(_ArrayEq):
    """Raw baseline: an RGB-D frame (rgb uint8 HxWx3, depth uint16 mm HxW, pinhole
    intrinsics) or a point cloud (float32 Nx3, frame as agreed with the receiver, e.g. the
    sender's base frame); the header pose places it in the sender's estimated world."""
    header: Header
    rgb: np.ndarray | None = None
    depth_mm: np.ndarray | None = None
    fx: float = 0.0
    fy: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    cloud: np.ndarray | None = None


@dataclass
class Fragment:
    """One piece of a packet too large for one step; reassembled by the receiver.

    inner_type is the type byte of the whole packet, so traces can attribute the bits."""
    robot_id: int
    msg_id: int
    index: int
    count: int
    inner_type: int
    data: bytes


Message = SemanticUpdate | Claim | StatusChange | Heartbeat | RawPayload | Fragment
