"""One robot's shared scene, edges and anchors (its objects live in scene/objects.py), and the
cross-robot frame alignment that brings a teammate's semantics into this robot's estimated
frame.

Everything stored here is in the *owner's* estimated world frame. A teammate's points must be
mapped with `FrameAligner.apply_*` before they are added.

Anchor fusion (3D voxel hashing, voxel cfg.voxel_m): per voxel we keep the
confidence-weighted average position and the maximum confidence seen. Averaging (rather than
keeping the single most confident point) lets repeated, noisy observations of one surface
converge on it; the max confidence says how much the best observation trusted the voxel and
is what eviction ranks by. The accumulated weight of a voxel is capped (WEIGHT_CAP), so once a
voxel is well supported new observations keep a fixed share of influence: the average can
follow a frame that slowly drifts instead of freezing on its first observations.
Memory: at most cfg.max_anchors voxels per map (the scene keeps two: own anchors, the
registration reference, and own + teammates'); beyond that the lowest max-confidence voxels
are evicted (ties: lower accumulated weight first, then voxel key), the same for the same input.
A position fix (scene/relocalize.py) moves my own observations in the fused map since my
previous fix by their share of its shift (VoxelAnchors.move; cfg.fix_moves_map): each voxel
also sums my observations' weight times my position variance when I made them, which is all
the move needs.
A teammate's anchors are fused once, under the correction current when they arrive: they
were expressed in the sender's frame *of that time*, so re-projecting them later with a
newer correction would be wrong as both frames drift on.

Edges: a world-aligned boolean BEV grid of cfg.edge_cell_m cells over the known boundary plus
EDGE_MARGIN_M on every side (so a drifted wall edge just outside the boundary is kept),
indexed [i along x, j along y] like the occupancy grid; fused by conservative union (a cell
once marked stays marked).

Alignment (FrameAligner): per sender, the planar rigid correction T_me_sender (x, y, yaw)
with p_me = R(yaw) p_sender + (x, y). It is estimated by a planar point-to-plane ICP of the
sender's anchors against the owner's own anchors (never teammates' anchors, which could be
misaligned themselves), initialised at the current correction (scene/registration.py).
A registration is accepted only with enough matched anchors, a high enough fitness, a low point-to-plane RMSE and a bounded
jump from the current correction, and when both robots' pose covariances allow the offset
and the turn it claims (FrameAligner._plausible); with cfg.align_shrink (on by default) its
offset at the overlap is first shrunk towards zero by what those covariances allow against the
registration's own error (confident robots' frames agree, and a registration is off by its own
error whatever the robots' drift); it is then blended in with gain
cfg.align_gain at the overlap (that share of the turn about the overlap's centre and of the
shift there), so one bad registration moves the correction only part-way and later messages
keep tracking the drift. The turn matters most: a correction is applied to everything a
sender reports, and a turn fitted to a small overlap moved reports 20 m away by metres
(0.08 rad, accepted while both headings were known to 0.02 rad: 2x noise, seed 1).
The jump bound (cfg.align_max_jump_m) means the correction is tracked from the start, when all
frames agree, rather than found from scratch: an offset beyond it is never accepted. The
constraint test (cfg.align_min_constraint: the weaker direction of the x, y information of
the matched normals against the stronger) is there because, with true poses (ideal
perception, where every correction should stay 0), registrations that slid along a shelf
row were accepted without it: robots held teammates' frames up to 0.95 m off (21 of 30
pairs over 0.15 m), and the phantom walls this drew closed the way to a target beside the
east wall for 100 steps (6 robots, seed 2). With it 4 of the 30 pairs are more than 0.15 m
off, 0.47 m at worst.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from testbed.comms.messages import FIX_SHIFT_WRAP_M
from testbed.geometry import apply_se2, se2, se2_about, se2_params, wrap_angle
from testbed.scene.registration import ICP_GATE0_M, MIN_FITNESS, Registration, planar_icp
from testbed.scene.relocalize import Relocalizer
from testbed.scene.settings import SceneConfig
from testbed.scene.voxels import voxel_keys

WEIGHT_CAP = 20.0        # max accumulated confidence weight of one anchor voxel
MIN_WEIGHT = 1e-3        # weight of a zero-confidence anchor (keeps averages defined)
EDGE_MARGIN_M = 1.0      # edge layer extent beyond the boundary

MAX_JUMP_YAW = np.radians(10.0)
YAW_GATE_CHI2 = 6.63     # chi2 1 dof 99 %: the relative turn of two frames


def position_variance(cov) -> float:
    """The mean of a pose covariance's x and y variances [m^2]."""
    cov = np.asarray(cov, float)
    return 0.5 * float(cov[0, 0] + cov[1, 1])


# ---------------------------------------------------------------------- anchors

class VoxelAnchors:
    """Confidence-weighted anchor voxels, bounded in number (see the module docstring)."""

    def __init__(self, voxel_m: float, max_voxels: int):
        self.voxel = float(voxel_m)
        self.max_voxels = int(max_voxels)
        self.keys = np.zeros(0, np.int64)
        self.wsum = np.zeros(0)          # accumulated confidence weight
        self.psum = np.zeros((0, 3))     # weight * position
        self.cmax = np.zeros(0)          # max confidence seen
        self.vsum = np.zeros((0, 0))     # per source: weight * its position variance, since its last fix
        self.column: dict[int, int] = {} # source (a robot id) -> its column of vsum

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, points: np.ndarray, conf: np.ndarray, var: float | None = None, source: int = -1) -> None:
        """var: the position variance [m^2] of the robot `source` that placed these points,
        when it placed them, so that its next position fix can move them (move); None: a fix
        never moves them."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        conf = np.asarray(conf, dtype=np.float64).reshape(-1)
        ok = np.isfinite(points).all(axis=1) & np.isfinite(conf)
        points, conf = points[ok], np.clip(conf[ok], 0.0, 1.0)
        if len(points) == 0:
            return
        w = np.maximum(conf, MIN_WEIGHT)
        k = None if var is None else self._column_of(source)
        v = np.zeros((len(w), self.vsum.shape[1]))
        if k is not None:
            v[:, k] = w * var
        self._merge(np.concatenate([self.keys, voxel_keys(points, self.voxel)]),
                    np.concatenate([self.wsum, w]), np.concatenate([self.psum, points * w[:, None]]),
                    np.concatenate([self.cmax, conf]), np.concatenate([self.vsum, v]))
        self._evict()

    def _merge(self, keys, wsum, psum, cmax, vsum) -> None:
        """Sum the entries of equal keys into one voxel each, and cap their weight."""
        uniq, inv = np.unique(keys, return_inverse=True)   # sorted keys: a canonical order
        n = len(uniq)
        self.keys = uniq
        self.wsum = np.bincount(inv, wsum, n)
        self.psum = np.stack([np.bincount(inv, psum[:, k], n) for k in range(3)], axis=1)
        self.cmax = np.full(n, -1.0)
        np.maximum.at(self.cmax, inv, cmax)
        self.vsum = np.zeros((n, vsum.shape[1]))
        for k in range(vsum.shape[1]):
            self.vsum[:, k] = np.bincount(inv, vsum[:, k], n)
        self._cap()

    def _column_of(self, source: int) -> int:
        if source not in self.column:
            self.column[source] = len(self.column)
            self.vsum = np.column_stack([self.vsum, np.zeros(len(self.vsum))])
        return self.column[source]

    def move(self, shift_xy: np.ndarray, var_before: float, source: int = -1) -> None:
        """A position fix moved the pose of robot `source` by shift_xy (in this map's frame),
        when its position variance was var_before. Since its previous fix its pose error has
        walked from what that fix left to what this one removed, in steps that do not depend
        on each other; so the error it had when its variance was v is, given the error at the
        end, v / var_before of it (the mean of a random walk bridged to its end point), and
        each of its observations since its previous fix moves by that share of the shift.
        The voxel sums are linear in the positions, so this moves exactly those observations'
        part of each voxel; voxels whose mean moves into another voxel merge with it."""
        k = self.column.get(source)
        if k is None:
            return
        weights = self.vsum[:, k:k + 1].copy()
        self.vsum[:, k] = 0.0   # the next fix moves only what comes after this one
        if len(self.keys) and var_before > 0:
            self.psum[:, :2] += weights * (np.asarray(shift_xy, float)[:2] / var_before)
            self._merge(voxel_keys(self.psum / self.wsum[:, None], self.voxel), self.wsum, self.psum,
                        self.cmax, self.vsum)

    def _cap(self) -> None:
        scale = np.minimum(1.0, WEIGHT_CAP / self.wsum)
        self.wsum *= scale
        self.psum *= scale[:, None]
        self.vsum *= scale[:, None]

    def _evict(self) -> None:
        if len(self.keys) <= self.max_voxels:
            return
        # keep the most confident; ties by weight then key, so eviction is deterministic
        order = np.lexsort((self.keys, -self.wsum, -self.cmax))
        keep = np.sort(order[: self.max_voxels])
        self.keys, self.wsum, self.psum, self.cmax, self.vsum = (
            self.keys[keep], self.wsum[keep], self.psum[keep], self.cmax[keep], self.vsum[keep])

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        return self.psum / self.wsum[:, None], self.cmax.copy()


# ---------------------------------------------------------------------- edges

class EdgeLayer:
    """Boolean BEV edge grid over the boundary plus a margin; conservative union."""

    def __init__(self, size: tuple[float, float], cell_m: float, margin_m: float = EDGE_MARGIN_M):
        self.cell = float(cell_m)
        self.origin = np.array([-margin_m, -margin_m])
        self.nx = int(np.ceil((size[0] + 2 * margin_m) / cell_m))
        self.ny = int(np.ceil((size[1] + 2 * margin_m) / cell_m))
        self.mask = np.zeros((self.nx, self.ny), bool)

    def add(self, cells_xy: np.ndarray) -> int:
        """Mark the cells holding these points (outside the layer: dropped); returns how
        many cells were newly marked."""
        xy = np.asarray(cells_xy, dtype=np.float64).reshape(-1, 2)
        ij = np.floor((xy - self.origin) / self.cell).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.nx) & (ij[:, 1] >= 0) & (ij[:, 1] < self.ny)
        i, j = ij[ok, 0], ij[ok, 1]
        before = int(self.mask.sum())
        self.mask[i, j] = True
        return int(self.mask.sum()) - before

    def cells(self) -> np.ndarray:
        i, j = np.nonzero(self.mask)
        return self.origin + (np.stack([i, j], axis=1) + 0.5) * self.cell


# ---------------------------------------------------------------------- alignment

class FrameAligner:
    """Per-sender planar correction T_me_sender; identity until a registration is accepted,
    and always with cfg.align False."""

    def __init__(self, cfg: SceneConfig):
        self.cfg = cfg
        self._params: dict[int, np.ndarray] = {}      # sender -> (x, y, yaw)
        self.accepted: dict[int, int] = {}
        self.rejected: dict[int, int] = {}
        self.last: dict[int, Registration | None] = {}

    # ------------------------------------------------------------------ estimate

    def update(self, sender: int, sender_points: np.ndarray, my_points: np.ndarray,
               prior_cov=None) -> bool:
        """Register the sender's anchors (its frame) against mine (my frame); True when the
        registration was accepted and blended into the correction. prior_cov: the 3x3 sum of
        both robots' pose covariances, which bounds how far apart (and turned) the frames can be."""
        if not self.cfg.align:
            return False
        ok = self._register(sender, sender_points, my_points, prior_cov)
        counter = self.accepted if ok else self.rejected
        counter[sender] = counter.get(sender, 0) + 1
        return ok

    def _register(self, sender, sender_points, my_points, prior_cov=None) -> bool:
        P = np.asarray(sender_points, dtype=np.float64).reshape(-1, 3)
        Q = np.asarray(my_points, dtype=np.float64).reshape(-1, 3)
        need = self.cfg.align_min_overlap
        self.last[sender] = None
        if len(P) < need or len(Q) < need:
            return False
        T0 = self.transform(sender)
        P0 = np.column_stack([apply_se2(T0, P[:, :2]), P[:, 2]])
        # only my anchors near the sender's can match: crop first (my map may be large)
        lo, hi = P0.min(axis=0) - ICP_GATE0_M, P0.max(axis=0) + ICP_GATE0_M
        Q = Q[((Q >= lo) & (Q <= hi)).all(axis=1)]
        if len(Q):
            Q = Q[np.isfinite(cKDTree(P0).query(Q, distance_upper_bound=ICP_GATE0_M)[0])]
        if len(Q) < need:
            return False
        reg = planar_icp(P0, Q, self.cfg.align_yaw)
        self.last[sender] = reg
        if (reg is None or reg.matched < need or reg.fitness < MIN_FITNESS
                or reg.rmse > self.cfg.align_max_rmse_m or reg.constraint < self.cfg.align_min_constraint):
            return False
        # the jump, measured at the overlap: a small yaw about the far-away frame origin
        # would otherwise read as a large translation
        c = P0[:, :2].mean(axis=0)
        dxy, dyaw = reg.T[:2, :2] @ c + reg.T[:2, 2] - c, se2_params(reg.T)[2]
        if np.hypot(*dxy) > self.cfg.align_max_jump_m or abs(dyaw) > MAX_JUMP_YAW:
            return False
        total = reg.T @ T0
        if prior_cov is not None and not self._plausible(total, c, prior_cov):
            return False
        if prior_cov is not None and self.cfg.align_shrink:
            dxy = self._shrunk_step(T0, dxy, c, prior_cov)
        # blend part-way at the overlap: a part of the turn about c, a part of the shift there
        # (blending the parameters about the frame origin would move the overlap elsewhere)
        g = self.cfg.align_gain
        self._params[sender] = se2_params(se2_about(g * np.r_[dxy, dyaw], c) @ T0)
        return True

    def _shrunk_step(self, T0: np.ndarray, dxy: np.ndarray, at: np.ndarray, prior_cov) -> np.ndarray:
        """The registration's step dxy at the overlap `at`, with the offset it registers there
        (the current correction T0's, off0, plus dxy) shrunk towards zero by what the robots'
        covariances allow: the two frames' offset there is about N(0, S), S both position
        covariances, and the registration measures it with error align_gate_floor_m, so its
        best estimate is S (S + floor^2 I)^-1 times the registered offset. Confident robots
        (S small) then keep their frames together instead of following registration noise."""
        S = np.asarray(prior_cov, float)[:2, :2]
        K = S @ np.linalg.inv(S + np.eye(2) * self.cfg.align_gate_floor_m ** 2)
        off0 = at - apply_se2(np.linalg.inv(T0), at[None])[0]   # T0 moves the sender's overlap by this
        return K @ (off0 + dxy) - off0

    def _plausible(self, T: np.ndarray, at: np.ndarray, prior_cov) -> bool:
        """Could the two frames be this far apart at the overlap `at`, and turned this much?
        Both start as the true frame, so their offset there is about as spread as both
        robots' position errors, and their relative turn as both heading errors (prior_cov:
        3x3, both pose covariances summed; a 2x2 one gates the offset only). A registration
        that slid along shelf rows (parallel walls fit at several offsets) claims an offset
        that confident robots cannot have; one fitted to a small overlap, a turn that would
        throw the sender's far-away reports metres off."""
        gate = self.cfg.align_gate_chi2
        if gate <= 0:
            return True
        cov = np.asarray(prior_cov, float)
        d = apply_se2(T, at[None])[0] - at
        S = cov[:2, :2] + np.eye(2) * self.cfg.align_gate_floor_m ** 2
        if float(d @ np.linalg.solve(S, d)) > gate:
            return False
        if cov.shape[0] < 3:
            return True
        yaw = se2_params(T)[2]
        return yaw ** 2 <= YAW_GATE_CHI2 * (cov[2, 2] + self.cfg.align_gate_floor_rad ** 2)

    # ------------------------------------------------------------------ use

    def correction(self, sender: int) -> tuple[float, float, float]:
        if not self.cfg.align:
            return (0.0, 0.0, 0.0)
        x, y, yaw = self._params.get(sender, np.zeros(3))
        return (float(x), float(y), float(yaw))

    def transform(self, sender: int) -> np.ndarray:
        """3x3 SE(2) matrix T_me_sender."""
        return se2(*self.correction(sender))

    def apply_xy(self, sender: int, xy: np.ndarray) -> np.ndarray:
        return apply_se2(self.transform(sender), xy)

    def apply_xyz(self, sender: int, xyz: np.ndarray) -> np.ndarray:
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        return np.column_stack([self.apply_xy(sender, xyz[:, :2]), xyz[:, 2]])

    def apply_yaw(self, sender: int, theta):
        return wrap_angle(np.asarray(theta, dtype=np.float64) + self.correction(sender)[2])


# ---------------------------------------------------------------------- the scene

class SharedScene:
    """One robot's shared scene, in its own estimated frame."""

    def __init__(self, cfg: SceneConfig, size: tuple[float, float], estimated_poses: bool = True):
        """estimated_poses: every robot acts on its estimated pose, so frames drift apart and
        need aligning (cfg.align), and teammates' anchors can fix this robot's position
        (cfg.relocalize; scene/relocalize.py). False (ideal perception: true poses): every
        frame is the world frame, and a registration could only add its own error, so
        neither runs."""

        self.cfg = cfg
        self.size = (float(size[0]), float(size[1]))
        self._own = VoxelAnchors(cfg.voxel_m, cfg.max_anchors)    # registration reference
        self._all = VoxelAnchors(cfg.voxel_m, cfg.max_anchors)    # own + teammates
        self._edges = EdgeLayer(self.size, cfg.edge_cell_m)
        self.aligner = FrameAligner(cfg if estimated_poses else cfg.model_copy(update={"align": False}))
        self._last_align: dict[int, float] = {}
        self.relocalizer = Relocalizer(cfg) if self.aligner.cfg.align and cfg.relocalize else None
        # fixes move the fused map (cfg.fix_moves_map) only where there are fixes: otherwise no
        # placement variance is summed and no header's fix shift is kept
        self._fixes_move_map = self.relocalizer is not None and cfg.fix_moves_map
        self._mates: dict[int, tuple[float, np.ndarray, float]] = {}   # sender -> its newest header's
        #                                                 stamp, fix shift and position variance

    # ------------------------------------------------------------------ anchors

    def add_own_anchors(self, points: np.ndarray, conf: np.ndarray, my_cov=None) -> None:
        """My anchors of one frame, placed with my pose covariance my_cov (None: a position
        fix never moves them)."""
        self._own.add(points, conf)
        self._all.add(points, conf, self._placement_variance(my_cov))

    def _placement_variance(self, cov) -> float | None:
        """What the fused map keeps of a placing robot's covariance for its next fix."""
        return position_variance(cov) if self._fixes_move_map and cov is not None else None

    def position_fixed(self, shift_xy, cov_before) -> None:
        """A position fix moved my pose by shift_xy; cov_before: my pose covariance just
        before it. With cfg.fix_moves_map, my own anchors in the fused map since my previous
        fix move with it, each by its share (VoxelAnchors.move). The registration reference
        (_own) stays as it was placed. Moving it too, with my frame corrections of teammates,
        changes every later registration and so what teammates' reports feed to planning;
        at 2x noise (seeds 0-4) that was no better than moving nothing, where moving the
        fused map alone, which changes no decision, cuts its error."""
        if self._fixes_move_map:
            self._all.move(shift_xy, position_variance(cov_before))

    def add_anchors(self, points: np.ndarray, conf: np.ndarray, sender: int, sender_cov=None) -> None:
        """A teammate's anchors, already in this robot's frame; sender_cov: its pose covariance
        when it sent them (None: its fixes never move them)."""
        self._all.add(points, conf, self._placement_variance(sender_cov), sender)

    def teammate_header(self, sender: int, stamp: float, fix_shift, sender_cov) -> None:
        """What a teammate's header says: where its sum of position fixes changed since its
        previous header, it was fixed in between, and with fixes moving the map its anchors in
        my fused map since its fix before move with it, each by its share (VoxelAnchors.move;
        its variance before the fix: the previous header's), the change turned into my frame."""
        if not self._fixes_move_map:
            return
        last = self._mates.get(sender)
        if last is not None and stamp < last[0]:
            return   # an older message, late
        fix = np.asarray(fix_shift, float)
        if last is not None:
            d = (fix - last[1] + FIX_SHIFT_WRAP_M / 2) % FIX_SHIFT_WRAP_M - FIX_SHIFT_WRAP_M / 2
            if np.abs(d).max() > 5e-4:   # a millimetre step on the wire
                self._all.move(self.aligner.transform(sender)[:2, :2] @ d, last[2], sender)
        self._mates[sender] = (stamp, fix, position_variance(sender_cov))

    def receive_anchors(self, sender: int, points: np.ndarray, conf: np.ndarray, t: float = 0.0,
                        prior_cov=None, sender_cov=None) -> bool:
        """A teammate's anchors in *its* frame: update the correction from them (at most every
        cfg.align_period_s per sender: frames drift slowly, registration is not free), then
        fuse them under it. prior_cov: both robots' pose covariances summed (3x3).
        Returns whether a registration was made and accepted."""
        accepted = False
        if t - self._last_align.get(sender, -np.inf) >= self.cfg.align_period_s:
            self._last_align[sender] = t
            accepted = self.aligner.update(sender, points, self._own.points()[0], prior_cov)
        self.add_anchors(self.aligner.apply_xyz(sender, points), conf, sender, sender_cov)
        return accepted

    def anchors(self) -> tuple[np.ndarray, np.ndarray]:
        """Fused anchors (own and teammates'): points Nx3 and max confidences N."""
        return self._all.points()

    def own_anchors(self) -> tuple[np.ndarray, np.ndarray]:
        return self._own.points()

    # ------------------------------------------------------------------ edges

    def add_edges(self, cells_xy: np.ndarray) -> int:
        """Edge cell centres (Nx2, this robot's frame); returns newly marked cells."""
        return self._edges.add(cells_xy)

    def edge_cells(self) -> np.ndarray:
        return self._edges.cells()

    def edge_mask(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The edge layer as a copy of its grid [i along x, j along y], its origin and cell."""
        return self._edges.mask.copy(), self._edges.origin.copy(), self._edges.cell
