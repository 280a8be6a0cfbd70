"""Locate package data (URDFs) without relying on the current directory."""
from importlib import resources
from pathlib import Path


def urdf_path(name: str) -> str:
    """A shipped URDF by file name, a user's file by path, or a pybullet_data model."""
    p = Path(name)
    if p.is_file():
        return str(p.resolve())
    shipped = resources.files("testbed.urdf") / name
    if shipped.is_file():
        return str(shipped)
    import pybullet_data

    data = Path(pybullet_data.getDataPath()) / name
    if data.is_file():
        return str(data)
    from testbed.errors import ConfigError

    raise ConfigError(f"model not found: {name}")
