"""Configuration of the shared scene and cross-robot alignment."""
from pydantic import Field

from testbed.settings_base import Section


class SceneConfig(Section):
    align: bool = True
    voxel_m: float = Field(0.2, gt=0, description="anchor fusion voxel")
    max_anchors: int = Field(20000, ge=100)
    object_gate_m: float = Field(1.0, gt=0, description="epsilon_o: same label within this is one object")
