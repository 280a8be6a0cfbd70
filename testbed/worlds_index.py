"""Find shipped worlds by name, or a user's world YAML by path."""
from importlib import resources
from pathlib import Path

from testbed.errors import ConfigError


def shipped() -> dict[str, Path]:
    root = resources.files("testbed.worlds")
    return {Path(p.name).stem: Path(str(p)) for p in root.iterdir() if p.name.endswith(".yaml")}


def world_path(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise ConfigError(f"no such world file: {name}")
        return p
    worlds = shipped()
    if name not in worlds:
        raise ConfigError(f"unknown world '{name}' (known: {', '.join(sorted(worlds))})")
    return worlds[name]
