"""Checks made before a command writes anything: the world a configuration builds (start
poses, target placement, model and robot files) and the output folder. Cheap: the layout is
generated with numpy only, files are looked up and parsed, no simulator starts."""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from testbed.config import Config, ConfigError

MODEL_SUFFIXES = (".urdf", ".sdf")


def world_rng(seed: int) -> np.random.Generator:
    """The world's generator as an episode draws it, so the layout checked here is the one the
    run builds."""
    from testbed.sim.seeds import Seeds

    return Seeds.split(seed, 1).world


def check_world(cfg: Config) -> None:
    """The layout the run's seed gives (start poses clear of obstacles, targets placeable) and
    the files it loads. Raises ConfigError."""
    from testbed.sim.layout import generate

    check_files(cfg)
    generate(cfg.world, cfg.run.robots, world_rng(cfg.run.seed))


def check_files(cfg: Config) -> None:
    """The models' files and the robot's URDF with the wheel joints it names (the same for every
    seed). Raises ConfigError."""
    from testbed.assets import urdf_path

    for i, m in enumerate(cfg.world.models):
        try:
            path = urdf_path(m.path)
        except ConfigError:
            raise ConfigError(f"world.models.{i}.path: no such file or pybullet_data model: {m.path}") from None
        if not path.endswith(MODEL_SUFFIXES):
            raise ConfigError(f"world.models.{i}.path: {m.path} is neither a URDF nor an SDF file")
    check_robot_urdf(cfg)


def check_robot_urdf(cfg: Config) -> None:
    """robot.urdf exists, parses as XML and has the wheel joints the config names."""
    from testbed.assets import urdf_path

    spec = cfg.robot
    try:
        path = urdf_path(spec.urdf)
    except ConfigError:
        raise ConfigError(f"robot.urdf: no such file: {spec.urdf}") from None
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise ConfigError(f"robot.urdf: {spec.urdf} is not a readable URDF: {e}") from None
    joints = {j.get("name") for j in root.iter("joint")}
    missing = [j for j in spec.left_wheels + spec.right_wheels if j not in joints]
    if missing:
        raise ConfigError(f"robot URDF {spec.urdf} has no joint named {missing[0]}")
    if spec.calibrate:   # a short drive in a private client; the episode reuses its result
        from testbed.robot.diffdrive import check_spec

        check_spec(spec, 1.0 / cfg.rates.physics_hz, cfg.rates.physics_solver_iterations)


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists() and p.parent != p:
        p = p.parent
    return p


def _can_create_in(folder: Path) -> bool:
    """os.access alone is not enough (root, read-only or immutable file systems, ACLs): make
    and remove an empty folder there."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".testbed-probe-", dir=folder))
    except OSError:
        return False
    return True


def check_out_dir(path: str | Path, option: str = "--out") -> None:
    """The output folder can be made (or exists as a folder) and written to. Raises ConfigError."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a folder")
    base = _existing_ancestor(path.absolute())
    if not base.is_dir():
        raise ConfigError(f"{option} {path}: {base} is a file, not a folder")
    if not _can_create_in(base):
        raise ConfigError(f"{option} {path}: cannot write in {base} (permission denied)")


def check_team_key(cfg: Config) -> None:
    """The key file or $TESTBED_TEAM_KEY a run would authenticate its packets with holds a usable key."""
    if not cfg.comms.authenticate:
        return
    from testbed.comms.keys import key_source_check

    try:
        key_source_check(cfg.comms.key_file)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def check_run(cfg: Config, out: str | Path) -> None:
    """Everything a run checks before it writes config.yaml into out."""
    check_world(cfg)
    check_out_dir(out)
    check_team_key(cfg)
    if cfg.channel.backend == "ns3":
        from testbed.comms.ns3_channel import PIP_HINT, available

        if not available():
            raise ConfigError(f"channel.backend=ns3 needs ns-3's Python bindings: {PIP_HINT}")
    if cfg.perception.edge_precision == "bfloat16":
        from testbed.perception.pidinet import require_bfloat16

        require_bfloat16()
    if cfg.perception.edge_backend in ("openvino", "cuda"):   # auto and torch always run
        from testbed.perception.pidinet import resolve_backend, resolve_precision

        resolve_backend(cfg.perception.edge_backend, resolve_precision(cfg.perception.edge_precision))
