"""Configuration of the EKF and the KISS-ICP front end."""
from pydantic import Field

from testbed.settings_base import Section


class EstimationConfig(Section):
    icp_enabled: bool = True
    icp_max_range_m: float = Field(8.0, gt=0)
    icp_min_range_m: float = Field(0.3, ge=0)
    icp_voxel_m: float = Field(0.1, gt=0)
    floor_cut_m: float = Field(0.08, ge=0, description="drop points below this height (robot frame)")
    ceiling_cut_m: float = Field(2.0, gt=0, description="drop points above this height")
    min_points: int = Field(150, ge=3, description="fewer points: registration is degenerate")
    gate_chi2: float = Field(11.34, gt=0, description="Mahalanobis gate, chi2 3 dof 99%")
    icp_sigma_xy: float = Field(0.05, gt=0)
    icp_sigma_theta: float = Field(0.02, gt=0)
    degeneracy_ratio: float = Field(0.05, gt=0, description="min/max eigenvalue ratio of the point spread")
