"""Configuration of the shared scene and cross-robot alignment."""
from pydantic import Field

from testbed.settings_base import Section


class SceneConfig(Section):
    align: bool = Field(
        True, description="register each teammate's anchors against mine and place its reports through "
        "that frame correction; with estimated poses only (ideal perception's true poses need none)")
    align_yaw: bool = Field(
        False, description="frame corrections rotate as well as shift; off because the gyro and the "
        "Manhattan heading already hold yaw to about a degree and turns fitted to small overlaps "
        "throw far reports off (docs/decisions/0011-shift-only-alignment.md)")
    voxel_m: float = Field(0.2, gt=0, description="anchor fusion voxel [m]")
    max_anchors: int = Field(
        20000, ge=100, description="most fused anchor voxels a robot keeps; the least confident go "
        "first, which cleans the map (uncapped maps score worse)")
    object_gate_m: float = Field(1.0, gt=0, description="epsilon_o: same label within this is one object [m]")
    object_gate_sigmas: float = Field(
        2.0, ge=0, description="between entities first placed by different robots, the gate widens to "
        "this many combined position sigmas (each includes its observer's pose uncertainty), or of the "
        "two frames' spread now where that is larger; 0: fixed gate")
    object_gate_max_m: float = Field(
        3.0, gt=0, description="the widest that gate gets (2x noise: frames 1.4 m std apart held two "
        "reports of one box 2.3-2.7 m apart for 45 steps under a 2 m cap)")
    sighting_max_heading_spread_m: float = Field(
        0.5, gt=0, description="an own detection is not fused (nor any box judged absent) when its "
        "range times the heading std exceeds this [m]: how far a heading correction could move it")
    edge_cell_m: float = Field(0.05, gt=0, description="cell of the shared BEV edge layer [m]")
    align_min_overlap: int = Field(40, ge=3, description="matched anchors needed to accept a frame correction")
    align_max_rmse_m: float = Field(0.08, gt=0, description="max point-to-plane RMSE of an accepted registration [m]")
    align_gain: float = Field(0.5, gt=0, le=1, description="blend of an accepted registration into the correction")
    align_shrink: bool = Field(
        True, description="shrink a registered frame offset towards zero by both robots' position "
        "covariances against the registration error (align_gate_floor_m) before blending it in; on "
        "because confident robots' frames already agree and alignment would otherwise add its "
        "registrations' error (docs/decisions/0007-alignment-shrink.md)")
    align_period_s: float = Field(5.0, ge=0, description="register a sender's anchors at most this often [s]")
    align_max_jump_m: float = Field(
        1.0, gt=0, description="largest accepted change of a correction at the overlap, per registration "
        "(a correction is tracked from the start, when all frames agree; 0.3 kept ideal-mode corrections "
        "smaller but lost the real 1 m offsets of 2x noise)")
    align_min_constraint: float = Field(
        0.1, ge=0, le=1, description="least ratio of the weaker to the stronger x, y information of a "
        "registration's matched normals (0: a single direction of walls, free to slide along them)")
    align_gate_chi2: float = Field(
        9.21, ge=0, description="refuse a frame correction whose offset at the overlap is further "
        "than this (squared Mahalanobis, chi2 2 dof 99 %) from zero under both robots' position "
        "covariances (the sender's header and mine: all frames agree at the start); 0 turns it off")
    align_gate_floor_m: float = Field(
        0.1, gt=0, description="std added to that covariance [m]: registration error and the time between "
        "the two robots' views of the overlap")
    align_gate_floor_rad: float = Field(
        0.02, gt=0, description="std added to both heading variances in the gate on a correction's "
        "turn [rad]")
    relocalize: bool = Field(
        True, description="with align on (semantic mode, estimated poses): fix my own position by "
        "registering my current anchors against teammates' anchors placed with a much smaller pose "
        "covariance than mine, fused by covariance intersection (scene/relocalize.py)")
    relocalize_own: bool = Field(
        False, description="also take my own anchors as references (loop closure on what I mapped "
        "while I was surer of my position); off: teammates' anchors only, cooperative localization")
    fix_moves_map: bool = Field(
        True, description="with relocalize: a robot's position fix moves the anchors it placed since "
        "its previous fix, in its own fused map and in its teammates' (its headers carry its sum of "
        "fixes), each by its share of the shift: its position variance when it placed them over "
        "its variance just before the fix (the error of a random walk, given where it ended)")
    relocalize_gate_chi2: float = Field(
        4.61, gt=0, description="refuse a position fix whose shift is further than this (squared "
        "Mahalanobis, chi2 2 dof; 4.61 is 90 %) under my position covariance plus the fix's own: it "
        "lies between the good fixes and the one-period-off fits of repeating rack uprights "
        "(docs/decisions/0006-position-fix-gate.md)")
    relocalize_period_s: float = Field(1.0, ge=0, description="try a position fix at most this often [s]")
    relocalize_confirm_s: float = Field(
        3.0, gt=0, description="a registration becomes a fix when the next, at most this much later "
        "[s], agrees")
    relocalize_agree_m: float = Field(
        0.15, gt=0, description="within this of each other [m]; 0.1 gave worse fused anchors at 2x noise")
    relocalize_far_shift_m: float = Field(
        0.3, gt=0, description="a registration that moves me further than this [m] must fit better "
        "(relocalize_far_fitness): repeating structure fits a view well at a wrong offset; 0.3 m is "
        "the good fixes' 90th percentile shift")
    relocalize_far_fitness: float = Field(
        0.8, ge=0, le=1, description="the fitness (0-1) such a far registration needs; 0.6, every "
        "registration's minimum, turns the rule off; 0.8 halves the missions with a fix over 0.4 m "
        "wrong at 2x noise (docs/decisions/0010-far-shift-fitness.md)")
    relocalize_min_std_m: float = Field(
        0.2, ge=0, description="try a position fix only when my position std (worst direction) is at "
        "least this [m]; 0.3 waited too long and gave worse fused anchors at 2x noise")
    relocalize_ref_ratio: float = Field(
        0.25, gt=0, le=1, description="use references placed with at most this share of my position "
        "variance (0.25: half my std)")
    relocalize_ref_max_std_m: float = Field(
        0.15, gt=0, description="and only references placed with a position std of at most this [m]; 0.3 "
        "gave no gain and a worse ATE at 2x noise")
    relocalize_sigma_m: float = Field(
        0.15, gt=0, description="std added to the references' placement std [m]: registration error "
        "and both robots' heading errors times range; 0.1 gave worse anchors, objects and ATE at 2x "
        "noise and 0.05 made robots confident on wrong fixes")
