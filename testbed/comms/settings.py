"""Configuration of the radio channel and of what the robots send."""
from typing import Literal

from pydantic import Field, field_validator, model_validator

from testbed import plugins
from testbed.comms.keys import KEY_ENV, MIN_KEY_BYTES, key_source_check
from testbed.settings_base import Section

MAX_MESSAGE_BYTES = 4 << 20   # default bound on a packet, a reassembled message, an inflated section


NS3_RATES = ("DsssRate1Mbps", "DsssRate2Mbps", "DsssRate5_5Mbps", "DsssRate11Mbps",
             "ErpOfdmRate6Mbps", "ErpOfdmRate12Mbps", "ErpOfdmRate24Mbps", "ErpOfdmRate54Mbps",
             "OfdmRate6Mbps", "OfdmRate12Mbps", "OfdmRate24Mbps", "OfdmRate54Mbps")
NS3_FAMILIES = {"802.11b": ("Dsss",), "802.11g": ("Dsss", "ErpOfdm"), "802.11a": ("Ofdm",)}
NS3_MTU_DEFAULT = 384
NS3_MTU_WHY = ("largest UDP payload per 802.11 frame [bytes], bigger packets are fragmented; at 384 the "
               "per-frame overhead lets 802.11b at 1 Mbit/s carry 4 raw streams (99 % delivered) but not 6 (91 %)")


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
    backend: Literal["builtin", "ns3"] = Field(
        "builtin", description="builtin: the B_max model above, with channel.model's loss; ns3: ns-3's 802.11 "
        "stack (pip install 'testbed[ns3]')")
    # ns-3 backend (docs/ns3.md): 802.11b at 1 Mbit/s DSSS carries about 0.9 Mbit/s of 1472-byte
    # broadcast frames (6 raw streams, 820 kbit/s, still fit: 98 % delivered); ns3_mtu_bytes sets
    # the per-frame overhead that puts the capacity between 4 raw streams (546 kbit/s) and 6
    ns3_standard: Literal["802.11b", "802.11g", "802.11a"] = Field("802.11b", description="PHY standard")
    ns3_rate: Literal[NS3_RATES] = Field(
        "DsssRate1Mbps", description="ns-3 WifiMode of every frame (broadcast, fixed rate): 1 Mbit/s puts the paper's raw streams at saturation")
    ns3_tx_dbm: float = Field(16.0, ge=-30, le=40, description="transmit power [dBm]; 16 (40 mW) is a common 2.4 GHz card's")
    ns3_propagation: Literal["log-distance", "friis"] = Field("log-distance", description="ns-3 propagation loss model")
    ns3_pathloss_exponent: float = Field(3.0, gt=0, le=10, description="log-distance exponent; 3 for an indoor space with obstacles")
    ns3_pl0_db: float = Field(40.05, ge=0, description="log-distance loss at 1 m [dB]; 40.05 is free space at 2.4 GHz")
    ns3_obstacle_loss_db: float = Field(
        0.0, ge=0, le=100, description="extra path loss per shelf, pillar or wall the line between two robots "
        "crosses [dB]; 0 = off, as ns-3's figures were measured; 6.9 is COST 231's multi-wall model's heavy wall")
    ns3_mtu_bytes: int = Field(NS3_MTU_DEFAULT, ge=64, le=2260, description=NS3_MTU_WHY)
    ns3_queue_delay_s: float = Field(
        1.0, gt=0, description="ns-3 MAC queue MaxDelay [s]: older frames are dropped; 1 s lets a step's burst drain over the whole default step (ns-3's own default is 0.5)")

    @model_validator(mode="after")
    def _ns3_rate_fits_standard(self):
        family = self.ns3_rate.split("Rate")[0]
        if family not in NS3_FAMILIES[self.ns3_standard]:
            raise ValueError(f"ns3_rate {self.ns3_rate} is not a {self.ns3_standard} rate "
                             f"(use a {' or '.join(NS3_FAMILIES[self.ns3_standard])}Rate... mode)")
        if self.backend == "ns3" and self.model != "lossy":
            raise ValueError(f"channel.model={self.model} runs on the built-in backend; with backend ns3 "
                             "ns-3's 802.11 stack is the channel")
        return self

    @field_validator("model")
    @classmethod
    def _known_model(cls, v: str) -> str:
        return plugins.CHANNELS.validate(v)


class CommsConfig(Section):
    heartbeat_s: float = Field(5.0, gt=0)
    delta_p_m: float = Field(0.3, gt=0, description="E2: object moved more than this")
    delta_theta_rad: float = Field(0.3, gt=0)
    delta_e: float = Field(0.005, gt=0, lt=1, description="E4: fires when never-sent edge cells exceed this fraction of the mask")
    # 68 x 50 RGB-D (3 + 2 bytes a pixel) is 136,000 bits: the paper's raw stream per robot and step
    raw_width: int = Field(68, ge=8)
    raw_height: int = Field(50, ge=8)
    raw_period_steps: int = Field(1, ge=1)
    compress: bool = True
    authenticate: bool = Field(
        True, description="tag every packet, fragments too, with HMAC-SHA256 under the team key; "
                          "off leaves CRC32 only, which anyone can recompute")
    hmac_bytes: int = Field(8, ge=4, le=32, description="bytes of the truncated tag; 8 (64 bits) as in "
                                                        "common truncated-MAC profiles")
    key_file: str = Field("", description=f"file holding the team key (at least {MIN_KEY_BYTES} bytes); "
                                          f"empty: ${KEY_ENV}, else a random key per run")
    hmac_key: str = Field("", exclude=True, description="no longer read; must stay empty: the key "
                                                        "never goes in a config file")
    anchor_step_m: float = Field(0.01, gt=0, description="fixed-point resolution of anchor positions")
    replay_window: int = Field(64, ge=1, le=1024, description="per sender, sequence numbers this far "
                                                              "below the highest accepted are rejected; 64 as in IPsec and DTLS")
    reassembly_timeout_steps: int = Field(50, ge=1, description="incomplete fragmented messages expire "
                                                                "after this many steps (50 s at the default 1 s step)")
    reassembly_messages: int = Field(32, ge=1, description="incomplete fragmented messages a receiver "
                                                           "holds at once, the oldest dropped first; 32: a few per teammate")
    max_message_bytes: int = Field(
        MAX_MESSAGE_BYTES, ge=4096, le=64 << 20,
        description="largest packet, reassembled message or decompressed section a receiver "
                    "takes, in bytes; 4 MiB: a 5,792 x 5,792 edge mask (the default 256 x 256 is 8 KiB)")

    @field_validator("hmac_key")
    @classmethod
    def _no_key_in_config(cls, v: str) -> str:
        if v:
            raise ValueError(f"the team key is not read from the configuration: put it in ${KEY_ENV} "
                             "or in a file named by comms.key_file")
        return v

    @field_validator("key_file")
    @classmethod
    def _key_file_usable(cls, v: str) -> str:
        if v:
            key_source_check(v)
        return v

    @model_validator(mode="after")
    def _raw_frame_fits(self):
        w, h = self.raw_width, self.raw_height
        if 12 * w * h + 1024 > self.max_message_bytes:   # a cloud frame: 12 bytes a point
            raise ValueError(f"a raw {w} x {h} frame does not fit comms.max_message_bytes="
                             f"{self.max_message_bytes}")
        return self
