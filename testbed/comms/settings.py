"""Configuration of the radio channel and of what the robots send."""
from typing import Literal

from pydantic import Field, field_validator

from testbed import plugins
from testbed.settings_base import Section


class ChannelConfig(Section):
    model: str = Field("lossy", description="channel model: lossy (loss_model, latency, bit errors, "
                       "blackouts), an installed testbed.channels plugin or package.module:Class")
    # holds 4 robots' raw streams (4 x 136.6 kbit) but not 6 (820 kbit), as in the paper
    bmax_bits: int = Field(700_000, ge=1, description="aggregate bits per step, all robots")
    loss: float = Field(0.0, ge=0, le=1, description="Bernoulli packet loss probability")
    loss_model: Literal["none", "bernoulli", "gilbert-elliott", "range"] = "bernoulli"
    ge_p: float = Field(0.01, ge=0, le=1, description="Gilbert-Elliott good->bad")
    ge_r: float = Field(0.5, ge=0, le=1, description="Gilbert-Elliott bad->good")
    ge_loss_good: float = Field(0.0, ge=0, le=1)
    ge_loss_bad: float = Field(1.0, ge=0, le=1)
    latency_s: float = Field(0.0, ge=0)
    bitrate_bps: float = Field(0.0, ge=0, description="per-bit latency; 0 = none")
    bit_error_rate: float = Field(0.0, ge=0, le=1)
    range_n: float = Field(3.0, gt=0, description="log-distance path-loss exponent")
    range_pl0_db: float = Field(40.0)
    range_tx_dbm: float = Field(0.0)
    range_noise_dbm: float = Field(-90.0)
    range_d0_m: float = Field(1.0, gt=0, description="reference distance d0 of the path-loss model")
    blackouts: list[tuple[int, int]] = Field(
        [], description="step windows [a, b] (inclusive) in which nothing is delivered")
    mtu_bytes: int = Field(0, ge=0, description="largest packet; bigger ones are fragmented; 0 = bmax_bits / 8")
    # a radio's transmit buffer: 1 Mbit holds about seven raw frames
    queue_bits: int = Field(1_000_000, ge=0, description="per-robot send queue bound; 0 = unbounded")

    @field_validator("model")
    @classmethod
    def _known_model(cls, v: str) -> str:
        return plugins.CHANNELS.validate(v)


class CommsConfig(Section):
    heartbeat_s: float = Field(5.0, gt=0)
    delta_p_m: float = Field(0.3, gt=0, description="E2: object moved more than this")
    delta_theta_rad: float = Field(0.3, gt=0)
    delta_e: float = Field(0.005, gt=0, lt=1, description="E4: fires when never-sent edge cells exceed this fraction of the mask")
    raw_payload: Literal["rgbd", "cloud"] = "rgbd"
    # 68 x 50 RGB-D (3 + 2 bytes a pixel) is 136,000 bits: the paper's raw stream per robot and step
    raw_width: int = Field(68, ge=8)
    raw_height: int = Field(50, ge=8)
    raw_period_steps: int = Field(1, ge=1)
    compress: bool = True
    hmac_key: str = ""
    hmac_bytes: int = Field(8, ge=4, le=32)
    anchor_step_m: float = Field(0.01, gt=0, description="fixed-point resolution of anchor positions")
    replay_window: int = Field(1024, ge=1, description="sequence numbers older than this are rejected")
    reassembly_timeout_steps: int = Field(50, ge=1, description="incomplete fragmented messages expire")
