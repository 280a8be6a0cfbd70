"""The whole configuration tree: world, robot, sensors, noise, estimation, perception,
channel, comms, scene, coordination, faults and run. YAML in, validated models out, one clear
error line (ConfigError) for anything a user can get wrong."""
from __future__ import annotations

import copy
import difflib
import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from testbed import plugins
from testbed.comms.settings import ChannelConfig, CommsConfig
from testbed.coordination.settings import CoordinationConfig, FaultsConfig
from testbed.errors import ConfigError
from testbed.estimation.settings import EstimationConfig
from testbed.perception.settings import PerceptionConfig
from testbed.scene.settings import SceneConfig
from testbed.sensors.settings import NoiseConfig, SensorsConfig
from testbed.settings_base import Section

MODES = tuple(plugins.MODES.builtins)   # the built-in run modes; run.mode takes any registered one


# Bounds that keep an episode's memory and time finite; generous for real use.
MAX_WORLD_SIDE_M = 200.0     # every robot holds planning and edge grids spanning the world
MAX_GRID_CELLS = 20_000_000  # cells of one such grid (a float32 grid this size is 80 MB per robot)
MAX_PHYSICS_HZ = 2000.0      # each simulated second costs this many PyBullet steps
MAX_STEP_S = 60.0            # one decision step; its physics substeps grow with it
MAX_EDGE_GRID = 4096         # edge masks are edge_grid x edge_grid per image


class Box(Section):
    """An axis-aligned box obstacle: centre (x, y), size (sx, sy), height."""
    x: float
    y: float
    sx: float = Field(gt=0)
    sy: float = Field(gt=0)
    height: float = Field(1.0, gt=0)
    kind: Literal["shelf", "pillar", "pallet", "wall", "box"] = "box"


class Model(Section):
    """A user's URDF/SDF model placed as a static obstacle (path, or a pybullet_data name)."""
    path: str
    x: float
    y: float
    yaw: float = 0.0
    z: float = 0.0
    scale: float = Field(1.0, gt=0)
    footprint: tuple[float, float] = Field((1.0, 1.0), description="planning footprint sx, sy [m]")


class ShelfRows(Section):
    """Procedural rows of shelves with aisles between them and cross-aisle gaps."""
    rows: int = Field(4, ge=0)
    x0: float = 6.0
    x1: float = 27.0
    y0: float = 4.0
    spacing: float = Field(3.6, gt=0, description="row pitch along y [m]")
    depth: float = Field(0.9, gt=0)
    height: float = Field(2.0, gt=0)
    segment: float = Field(6.0, gt=0, description="shelf length between cross-aisle gaps")
    gap: float = Field(2.0, ge=0)
    jitter: float = Field(0.3, ge=0, description="seeded jitter of each segment [m]")


class TargetSpec(Section):
    count: int = Field(10, ge=0)
    labels: list[str] = ["red", "green", "blue"]
    region: tuple[float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0), description="xmin, ymin, xmax, ymax; zeros: whole boundary")
    size: float = Field(0.25, gt=0)
    clearance: float = Field(0.5, ge=0, description="min distance to obstacles and each other")
    fixed: list[tuple[float, float]] = Field([], description="explicit positions instead of random")


class Pose2D(Section):
    x: float
    y: float
    yaw: float = 0.0


class RatesConfig(Section):
    physics_hz: float = Field(120.0, ge=10)
    physics_solver_iterations: int = Field(
        50, ge=1, le=1000, description="constraint solver iterations per physics step (more: less "
        "wheel creep; 10, PyBullet's default, lets a noiseless robot's wheels creep 2.8 cm on the "
        "warehouse route, 50 0.4 cm)")
    control_hz: float = Field(10.0, gt=0)
    step_s: float = Field(1.0, gt=0, description="decision and communication step")

    @model_validator(mode="after")
    def _consistent(self):
        if self.physics_hz > MAX_PHYSICS_HZ:
            raise ValueError(f"physics_hz at most {MAX_PHYSICS_HZ:g} (each simulated second costs "
                             "physics_hz physics steps)")
        if self.step_s > MAX_STEP_S:
            raise ValueError(f"step_s at most {MAX_STEP_S:g} s (each step runs step_s x physics_hz "
                             "physics steps before the robots decide again)")
        if self.control_hz > self.physics_hz:
            raise ValueError("control_hz must not exceed physics_hz")
        if self.control_hz * self.step_s < 1 - 1e-9:
            raise ValueError("step_s must hold at least one control tick")
        return self


class WorldConfig(Section):
    name: str = "world"
    size: tuple[float, float] = Field((30.0, 20.0), description="boundary x, y [m], origin at a corner")
    wall_height: float = Field(2.5, gt=0)
    depot: tuple[float, float, float, float] = Field((0.5, 0.5, 3.5, 3.5), description="xmin, ymin, xmax, ymax")
    depot_clearance_m: float = Field(
        1.0, ge=0, description="targets lie at least this far from the depot; a box seen nearer is a delivered one")
    shelves: ShelfRows = ShelfRows()
    boxes: list[Box] = []
    pillars: int = Field(6, ge=0, description="random pillars placed by seed")
    pallets: int = Field(6, ge=0, description="random pallets placed by seed")
    models: list[Model] = []
    targets: TargetSpec = TargetSpec()
    starts: list[Pose2D] = Field([], description="robot start poses; empty: a row next to the depot")
    textures: bool = Field(True, description="procedural textures on floor, walls and obstacles")

    @model_validator(mode="after")
    def _inside(self):
        w, h = self.size
        if w <= 0 or h <= 0:
            raise ValueError("size must be positive")
        if max(w, h) > MAX_WORLD_SIDE_M:
            raise ValueError(f"size at most {MAX_WORLD_SIDE_M:g} m a side (every robot keeps grids "
                             "spanning the world in memory)")
        x0, y0, x1, y1 = self.depot
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise ValueError("depot must lie inside the boundary")
        for x, y in self.targets.fixed:
            if not (0 < x < w and 0 < y < h):
                raise ValueError(f"target at ({x}, {y}) lies outside the boundary")
            if x0 - self.depot_clearance_m < x < x1 + self.depot_clearance_m and \
                    y0 - self.depot_clearance_m < y < y1 + self.depot_clearance_m:
                raise ValueError(f"target at ({x}, {y}) lies within depot_clearance_m of the depot")
        for s in self.starts:
            if not (0 < s.x < w and 0 < s.y < h):
                raise ValueError(f"start pose ({s.x}, {s.y}) lies outside the boundary")
        return self


class RobotSpec(Section):
    """A differential-drive (or skid-steer) robot: URDF plus what the controller must know."""
    urdf: str = "diffbot.urdf"
    left_wheels: list[str] = ["left_wheel_joint"]
    right_wheels: list[str] = ["right_wheel_joint"]
    wheel_radius: float = Field(0.08, gt=0)
    track: float = Field(0.33, gt=0, description="distance between left and right wheels [m]")
    max_speed: float = Field(1.0, gt=0, description="m/s")
    max_omega: float = Field(2.0, gt=0, description="rad/s")
    max_accel: float = Field(2.0, gt=0, description="m/s^2")
    max_alpha: float = Field(4.0, gt=0, description="rad/s^2")
    wheel_force: float = Field(40.0, gt=0, description="max motor force/torque")
    radius: float = Field(0.3, gt=0, description="footprint radius for planning [m]")
    camera_link: str = "camera_link"
    camera_height: float = Field(0.4, gt=0, description="camera height when the URDF has no camera link")
    camera_x: float = Field(0.2, description="camera forward offset when the URDF has no camera link")
    payload_z: float = Field(0.2, description="height of the payload point above the base origin")
    reach_m: float = Field(0.7, gt=0, description="pickup distance")
    base_z: float = Field(0.0, description="spawn height of the base origin")
    scale: float = Field(1.0, gt=0)
    base_yaw_offset: float = Field(
        0.0, ge=-math.pi, le=math.pi, description="direction the robot drives, as an angle in its base "
        "frame [rad]: 0 is the base's +x (the diffbot, Husky), -1.5708 its -y (pybullet_data's r2d2)")
    left_sign: Literal[1, -1] = Field(1, description="+1 where a positive joint velocity rolls the left "
                                      "wheels forward, -1 where their joint axis points the other way")
    right_sign: Literal[1, -1] = Field(1, description="as left_sign, for the right wheels")
    calibrate: bool = Field(True, description="drive the robot briefly in a private simulation at start "
                            "and refuse one that does not go forward or turns the wrong way (costs "
                            "about 0.1 s once per process)")


class RunConfig(Section):
    mode: str = Field("semantic", description="run mode: semantic, raw, oracle, none, an installed "
                      "testbed.modes plugin or package.module:Class; semantic is the paper's method")
    robots: int = Field(4, ge=1, le=12)
    seed: int = Field(0, ge=0)
    max_steps: int = Field(1500, ge=1)
    stop_when_done: bool = Field(True, description="end the episode once every target is delivered; "
                                 "false: always run max_steps (memory and speed runs)")
    threads: int = Field(1, ge=1, description="threads for torch and KISS-ICP in one episode")
    profile: bool = False
    snapshot_every: int = Field(100, ge=0, description="scene_<step>.png every this many steps and at the end "
                                "(semantic mode; 0: none)")
    snapshot_robot: int = Field(0, ge=0, description="whose shared scene the snapshots show")

    @field_validator("mode")
    @classmethod
    def _known_mode(cls, v: str) -> str:
        return plugins.MODES.validate(v)


class Config(Section):
    world: WorldConfig = WorldConfig()
    rates: RatesConfig = RatesConfig()
    robot: RobotSpec = RobotSpec()
    sensors: SensorsConfig = SensorsConfig()
    noise: NoiseConfig = NoiseConfig()
    estimation: EstimationConfig = EstimationConfig()
    perception: PerceptionConfig = PerceptionConfig()
    channel: ChannelConfig = ChannelConfig()
    comms: CommsConfig = CommsConfig()
    scene: SceneConfig = SceneConfig()
    coordination: CoordinationConfig = CoordinationConfig()
    faults: FaultsConfig = FaultsConfig()
    run: RunConfig = RunConfig()

    @model_validator(mode="after")
    def _starts(self):
        if self.world.starts and len(self.world.starts) < self.run.robots:
            raise ValueError(f"{self.run.robots} robots but only {len(self.world.starts)} start poses")
        if self.run.snapshot_every and self.run.snapshot_robot >= self.run.robots:
            raise ValueError(f"run.snapshot_robot={self.run.snapshot_robot} but only {self.run.robots} robots")
        self._grids_bounded()
        return self

    def _grids_bounded(self) -> None:
        """World-spanning grids (planning, shared edge layer) and the edge mask stay in memory."""
        w, h = self.world.size
        # the shared edge layer reaches 1 m beyond the boundary (scene.shared_scene.EDGE_MARGIN_M)
        for key, cell, margin in (("coordination.grid_cell_m", self.coordination.grid_cell_m, 0.0),
                                  ("scene.edge_cell_m", self.scene.edge_cell_m, 1.0)):
            cells = math.ceil((w + 2 * margin) / cell) * math.ceil((h + 2 * margin) / cell)
            if cells > MAX_GRID_CELLS:
                raise ValueError(f"{key}={cell:g} gives {cells:.3g} cells over a {w:g} x {h:g} m world, "
                                 f"at most {MAX_GRID_CELLS:.3g} (every robot keeps this grid in memory)")
        if self.perception.edge_grid > MAX_EDGE_GRID:
            raise ValueError(f"perception.edge_grid at most {MAX_EDGE_GRID} (each image's edge mask "
                             "is edge_grid x edge_grid cells)")


# ---------------------------------------------------------------- loading and overrides

def _one_line(err: ValidationError) -> str:
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "config"
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        near = suggest([str(p) for p in e["loc"] if not isinstance(p, int)])
        msg = "unknown key" + (f" (did you mean {near}?)" if near else "")
    more = f" (and {len(err.errors()) - 1} more)" if len(err.errors()) > 1 else ""
    return f"{where}: {msg}{more}"


def read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"no such file: {path}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise ConfigError(f"{path}:{where} YAML syntax error: {getattr(e, 'problem', e)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def merge(base: dict, over: dict) -> dict:
    """Deep merge: mappings merge key by key, everything else replaces."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def suggest(keys: list[str]) -> str | None:
    """The known key(s) nearest to a mistyped one: a close name in the section where the path
    leaves the tree (noise.scal -> noise.scale), else keys of that name in other sections
    (loss -> channel.loss)."""
    from testbed.config_index import keys as all_keys

    leaves: dict[str, list[str]] = {}
    for key in all_keys(Config):
        leaves.setdefault(key.path.rsplit(".", 1)[-1], []).append(key.path)
    model: Any = Config
    for i, k in enumerate(keys):
        fields = getattr(model, "model_fields", None)
        if fields is None:
            return None
        if k not in fields:
            if len(keys) == 1 and k in leaves:    # a key without its section
                return " or ".join(leaves[k][:3])
            near = difflib.get_close_matches(k, list(fields), n=1)
            if near:
                return ".".join(keys[:i] + near)
            break
        ann = fields[k].annotation
        model = ann if isinstance(ann, type) and issubclass(ann, Section) else None
    near = difflib.get_close_matches(keys[-1], list(leaves), n=1)
    return " or ".join(leaves[near[0]][:3]) if near else None


def _known_path(keys: list[str]) -> None:
    """Raise ConfigError unless keys name a field of the Config tree."""
    model: Any = Config
    for i, k in enumerate(keys):
        fields = getattr(model, "model_fields", None)
        if fields is None or k not in fields:
            near = suggest(keys)
            raise ConfigError(f"unknown config key: {'.'.join(keys[:i + 1])}"
                              + (f" (did you mean {near}?)" if near else ""))
        ann = fields[k].annotation
        model = ann if isinstance(ann, type) and issubclass(ann, Section) else None


def parse_override(item: str) -> tuple[list[str], Any]:
    if "=" not in item:
        raise ConfigError(f"--set expects key=value, got: {item}")
    key, raw = item.split("=", 1)
    keys = key.strip().split(".")
    if keys[0] not in Config.model_fields and keys[0] in RunConfig.model_fields:
        keys = ["run"] + keys  # shorthand: --set robots=6
    _known_path(keys)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return keys, value


def apply_overrides(data: dict, overrides: dict[str, Any] | list[str]) -> dict:
    """Set dotted keys ('noise.scale', or 'robots' for run.robots) in a raw config dict."""
    items = overrides.items() if isinstance(overrides, dict) else [parse_override(s) for s in overrides]
    out = copy.deepcopy(data)
    for keys, value in items:
        if isinstance(keys, str):
            keys, _ = parse_override(f"{keys}=0")
        node = out
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"cannot set {'.'.join(keys)}: {k} is not a section")
        node[keys[-1]] = value
    return out


def validate(data: dict) -> Config:
    try:
        return Config.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_one_line(e)) from None


def dump(cfg: Config) -> str:
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)


def load(world: str, config_files: list[str] = (), overrides: list[str] | dict = (),
         **run: Any) -> Config:
    """World name or path, then partial YAML layers, then --set overrides, then run keys."""
    from testbed.worlds_index import world_path

    path = world_path(world)
    data = read_yaml(path)
    if not data:
        raise ConfigError(f"{path}: the world file is empty")
    if not isinstance(data.get("world"), dict):
        raise ConfigError(f"{path}: a world file needs a 'world:' mapping (size, depot, obstacles)")
    for f in config_files:
        data = merge(data, read_yaml(Path(f)))
    data = apply_overrides(data, overrides)
    for k, v in run.items():
        if v is not None:
            data.setdefault("run", {})[k] = v
    return validate(data)
