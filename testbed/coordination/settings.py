"""Configuration of allocation, exploration, planning and motion."""
from pydantic import Field

from testbed.settings_base import Section


class CoordinationConfig(Section):
    alpha: float = Field(1.0, ge=0, description="allocation cost weight on distance")
    beta: float = Field(5.0, ge=0, description="allocation cost weight on being busy")
    claim_timeout_s: float = Field(
        15.0, gt=0, description="a claim lapses when its holder is silent this long (three heartbeats; a "
        "holder heard again restores its claim, see Fusion._claims_of)")
    grid_cell_m: float = Field(0.2, gt=0)
    inflate_m: float = Field(0.45, ge=0, description="obstacle inflation for planning: the robot reaches 0.29 m from its centre, plus margin")
    frontier_min_cells: int = Field(4, ge=1)
    replan_s: float = Field(3.0, gt=0)
    lookahead_m: float = Field(0.6, gt=0)
    teammate_spread_m: float = Field(4.0, ge=0, description="frontier penalty radius around teammates' goals")
    searched_range_m: float = Field(
        4.0, ge=0, description="a frontier inside a teammate's camera view (from the pose in its message "
        "headers) out to this range counts as searched, see coordination/searched.py; 0 turns it off")
    searched_penalty_m: float = Field(
        30.0, ge=0, description="frontier score penalty [m of path] for a fully searched frontier cluster")


class FaultsConfig(Section):
    kill_robot: int = Field(-1, ge=-1, description="robot index to kill, -1 none")
    kill_step: int = Field(-1, ge=-1)
    kill_holding: bool = Field(False, description="kill at the first step from kill_step on at which the robot holds a claim or a load")
    blackout_start: int = Field(-1, ge=-1)
    blackout_end: int = Field(-1, ge=-1)
