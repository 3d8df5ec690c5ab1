"""Where the robots' params files live, from the source tree or an installed package."""

from __future__ import annotations

from pathlib import Path

from .core.config import RobotConfig, load_config
from .core.errors import ConfigError


def params_directory() -> Path:
    """The folder holding ``<robot>.yaml``: ``params/`` of the source tree or share/ismpc_ros."""
    source = Path(__file__).resolve().parent.parent / "params"
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("ismpc_ros")) / "params"
    except Exception:  # noqa: BLE001 - ament index missing or package not installed
        return source


def known_robots() -> list[str]:
    """Robot names with a params file."""
    return sorted(p.stem for p in params_directory().glob("*.yaml"))


def load_robot(robot: str, overrides: dict[str, object] | None = None) -> RobotConfig:
    """Load and validate ``params/<robot>.yaml``, with optional parameter overrides.

    Raises:
        ConfigError: unknown robot (naming the known ones), or a file that is not readable
            text, not YAML or holds an invalid parameter; or an invalid override.

    """
    known = known_robots()
    path = params_directory() / f"{robot}.yaml"
    if robot not in known or not path.is_file():
        raise ConfigError("robot", robot, f"unknown robot (known: {', '.join(known) or 'none'})")
    try:
        config = load_config(path)
    except (UnicodeDecodeError, OSError) as exc:
        raise ConfigError("params_file", str(path), f"cannot be read as text: {exc}") from None
    return config.replace(**overrides) if overrides else config
