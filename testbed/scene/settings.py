"""Configuration of the shared scene and cross-robot alignment."""
from pydantic import Field

from testbed.settings_base import Section


class SceneConfig(Section):
    align: bool = Field(
        True, description="register each teammate's anchors against mine and place its reports through "
        "that frame correction; with estimated poses only (ideal perception's true poses need none)")
    align_yaw: bool = Field(
        False, description="corrections rotate as well as shift (false, the default: shift only; the "
        "gyro and the Manhattan heading hold every robot's yaw to about a degree, and turns fitted to "
        "small overlaps threw far reports off: at 2x noise shift-only kept every duplicate entity "
        "under 3 steps, where rotating corrections let one last 25)")
    voxel_m: float = Field(0.2, gt=0, description="anchor fusion voxel")
    max_anchors: int = Field(20000, ge=100)
    object_gate_m: float = Field(1.0, gt=0, description="epsilon_o: same label within this is one object")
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
    edge_cell_m: float = Field(0.05, gt=0, description="cell of the shared BEV edge layer")
    align_min_overlap: int = Field(40, ge=3, description="matched anchors needed to accept a frame correction")
    align_max_rmse_m: float = Field(0.08, gt=0, description="max point-to-plane RMSE of an accepted registration")
    align_gain: float = Field(0.5, gt=0, le=1, description="blend of an accepted registration into the correction")
    align_shrink: bool = Field(
        True, description="shrink a registered frame offset towards zero by both robots' position "
        "covariances against the registration error (align_gate_floor_m) before blending it in "
        "(FrameAligner._shrunk_step): confident robots' frames agree, and without it alignment "
        "added its registrations' error. Seeds 0-4, with / without: no odometry or gyro noise, "
        "sensors at 2x (`--preset alignment-floor`): fused anchors 0.059 / 0.077 m (alignment off "
        "0.057), mission objects 0.092 / 0.118 (0.069); half noise: anchors 0.032 / 0.036, objects 0.065 / "
        "0.087 (off 0.076). Nominal, 20 seeds: anchors 0.050 / 0.055, objects 0.086 / 0.093, ATE "
        "0.140 / 0.144; 2x, 20 seeds: level (docs/NOTES.md #6, session 18)")
    align_period_s: float = Field(5.0, ge=0, description="register a sender's anchors at most this often")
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
        0.1, gt=0, description="std added to that covariance: registration error and the time between "
        "the two robots' views of the overlap")
    align_gate_floor_rad: float = Field(
        0.02, gt=0, description="std added to both heading variances in the gate on a correction's turn")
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
        4.61, gt=0, description="refuse a registration whose shift is further than this (squared "
        "Mahalanobis) from zero under my position covariance plus the fix's own (chi2 2 dof: 4.61 is "
        "90 %, 9.21 99 %). Rack uprights repeat along an aisle: a view registers onto well-placed "
        "references 0.6-0.9 m off along it, and with the heading's turn term (estimation."
        "heading_turn_std) such shifts passed 9.21; at nominal noise, ten seeds, 4.61 refused them "
        "(seeds 5 and 8: ATE 0.155 and 0.228 m against 0.309 and 0.332 at 9.21, the worst fix 0.12 and "
        "0.39 m off against 0.78 and 0.86) and kept the good fixes (docs/NOTES.md #4)")
    relocalize_period_s: float = Field(1.0, ge=0, description="try a position fix at most this often")
    relocalize_confirm_s: float = Field(
        3.0, gt=0, description="a registration becomes a fix when the next, at most this much later, agrees")
    relocalize_agree_m: float = Field(0.15, gt=0, description="within this of each other")
    relocalize_far_shift_m: float = Field(
        0.3, gt=0, description="a registration that moves me further than this must fit better: "
        "repeating structure fits a view well at a wrong offset (docs/NOTES.md #6)")
    relocalize_far_fitness: float = Field(
        0.8, ge=0, le=1, description="the fitness such a registration needs (0.6, every registration's "
        "minimum MIN_FITNESS, turns the rule off). At 2x noise, 10 seeds: fused anchors 0.111 against "
        "0.127 m off, 4 against 8 missions with a fix over 0.4 m wrong; at nominal noise the same "
        "detection error over 10 seeds (docs/NOTES.md #6)")
    relocalize_min_std_m: float = Field(
        0.2, ge=0, description="try only when my position std (worst direction) is at least this "
        "(0.3 at 2x noise: fused anchors 0.228 against 0.189 m, 10 seeds; see docs/NOTES.md)")
    relocalize_ref_ratio: float = Field(
        0.25, gt=0, le=1, description="use references placed with at most this share of my position "
        "variance (0.25: half my std)")
    relocalize_ref_max_std_m: float = Field(
        0.15, gt=0, description="and only references placed with a position std of at most this")
    relocalize_sigma_m: float = Field(
        0.15, gt=0, description="std added to the references' placement std: registration error and "
        "both robots' heading errors times range (at 2x noise fixes were 0.05-0.1 m off the truth, "
        "some 0.4-0.5 m). 0.1 gave worse anchors, objects and ATE than 0.15 at 2x "
        "noise, and 0.05 made robots confident on wrong fixes. (A robot that has taken a fix never "
        "places references, whatever its covariance: its headers carry its sum of fixes.)")
