"""Configuration of edges, anchors and object detection."""
from typing import Literal

from pydantic import Field, field_validator

from testbed import plugins
from testbed.settings_base import Section


class PerceptionConfig(Section):
    mode: Literal["realistic", "ideal"] = "realistic"
    edge_model: Literal["tiny", "tiny-l", "small", "small-l", "full", "full-l", "canny"] = "tiny"
    edge_precision: Literal["float32", "bfloat16", "auto"] = Field(
        "float32", description="PiDiNet arithmetic: bfloat16 is about 1.4x faster on CPUs with "
        "AVX512-BF16 and scores 0.004 lower ODS; auto picks it where native. Results depend on it")
    edge_front_end: str = Field("", description="edge front end: pidinet, canny, ideal or package.module:Class; "
                                "empty: ideal with ideal perception, else canny or pidinet by edge_model")
    edge_backend: Literal["auto", "torch", "openvino", "cuda"] = Field(
        "auto", description="what runs PiDiNet: auto takes OpenVINO on the CPU for float32 where it is "
        "installed (probabilities within 1e-6 of torch; on shared cores its single images no longer stall "
        "on torch's spinning threads), else torch; cuda: torch on the GPU, the team's frames in one batch")
    edge_overlap: bool = Field(True, description="infer each robot's edges in a background thread beside "
                               "the next robot's frame (OpenVINO backend only; same results, uses a second core)")
    edge_threshold: float = Field(0.5, gt=0, lt=1)
    edge_grid: int = Field(256, ge=8, description="edge mask is edge_grid x edge_grid bits")
    edge_cell_m: float = Field(0.05, gt=0, description="bird's-eye cell size of the edge mask")
    anchor_budget: int = Field(1200, ge=1)
    anchor_voxel_m: float = Field(0.25, gt=0, description="anchor voxel; about the planning grid cell, which is all a receiver resolves")
    anchor_bits: int = Field(48, ge=24, le=96)
    anchor_nb_neighbors: int = Field(8, ge=1, description="neighbours in statistical outlier removal")
    anchor_std_ratio: float = Field(2.0, gt=0, description="outlier if mean neighbour distance > mean + ratio * std")
    anchor_stride: int = Field(2, ge=1, description="back-project every n-th depth pixel per axis for anchors and "
                               "edge heights (2: about 3,000 points a 128 x 96 frame, several a 0.25 m voxel)")
    edge_z_min: float = Field(0.05, description="anchor and edge points at or below this height above the "
                             "levelled floor are floor (dropped) [m]")
    edge_z_max: float = Field(2.0, description="anchor and edge points at or above this height are ceiling "
                             "(dropped) [m]")
    detector: str = Field("", description="target detector: colour, ideal or package.module:Class; "
                          "empty: ideal with ideal perception, else colour")
    detect_range_m: float = Field(6.0, gt=0)
    detect_min_pixels: int = Field(4, ge=1, description="smallest colour blob taken as a target")

    @field_validator("edge_front_end")
    @classmethod
    def _known_front_end(cls, v: str) -> str:
        return plugins.EDGES.validate(v) if v else v

    @field_validator("detector")
    @classmethod
    def _known_detector(cls, v: str) -> str:
        return plugins.DETECTORS.validate(v) if v else v
