"""The controllers a closed-loop run can use, by the names of the command line."""

from __future__ import annotations

from .core.config import RobotConfig
from .core.errors import ConfigError
from .core.simulation import TimingAdapter
from .core.sta import StepTimingAdapter

CONTROLLERS = ("ismpc", "ismpc-sta")


def timing_adapter_for(controller: str, config: RobotConfig) -> TimingAdapter:
    """The timing adapter of a controller; plain IS-MPC gets STA in monitoring mode only.

    Raises:
        ConfigError: unknown controller name.

    """
    if controller == "ismpc-sta":
        return StepTimingAdapter(config, enabled=True)
    if controller == "ismpc":
        return StepTimingAdapter(config, enabled=False)
    raise ConfigError("controller", controller, f"must be one of {', '.join(CONTROLLERS)}")


def with_footprint(config: RobotConfig, footprint_m: float | None) -> RobotConfig:
    """The config with the ZMP region size d_z set on both axes (None: unchanged)."""
    if footprint_m is None:
        return config
    return config.replace(footprint_x_m=footprint_m, footprint_y_m=footprint_m)
