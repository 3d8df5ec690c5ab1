"""Robot and controller parameters: one frozen record, validated once at the boundary.

The same table of parameter specifications serves the YAML loader used by the command line and
the ROS nodes, which declare every entry with its description and range.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .qp_backends import BACKENDS


@dataclass(frozen=True)
class ParamSpec:
    """Specification of one parameter: name, type, default, inclusive range, description."""

    name: str
    kind: type
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None  # for list-valued parameters


PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("robot_name", str, "hrp4", "name of the robot the parameters describe"),
    ParamSpec("mass_kg", float, 39.0, "total mass m [kg]", 1e-3, 1e4),
    ParamSpec("com_height_m", float, 0.75, "constant CoM height z_c [m]", 1e-3, 10.0),
    ParamSpec("gravity_mps2", float, 9.81, "gravity acceleration g [m/s^2]", 0.1, 100.0),
    ParamSpec("footprint_x_m", float, 0.08, "ZMP region size d_z,x [m]", 1e-4, 1.0),
    ParamSpec("footprint_y_m", float, 0.08, "ZMP region size d_z,y [m]", 1e-4, 1.0),
    ParamSpec(
        "admissible_x_m", float, 0.5, "kinematic admissible region size d_a,x [m]", 1e-4, 5.0
    ),
    ParamSpec(
        "admissible_y_m", float, 0.16, "kinematic admissible region size d_a,y [m]", 1e-4, 5.0
    ),
    ParamSpec("foot_separation_m", float, 0.2, "nominal lateral foot distance ell [m]", 0.0, 2.0),
    ParamSpec("sampling_time_s", float, 0.01, "IS-MPC sampling time delta [s]", 1e-4, 1.0),
    ParamSpec("horizon_steps", int, 100, "control horizon C (T_c = C delta) [samples]", 2, 2000),
    ParamSpec("step_duration_s", float, 0.5, "candidate step duration T_s [s]", 0.05, 10.0),
    ParamSpec(
        "double_support_duration_s",
        float,
        0.2,
        "candidate double support duration T_ds [s]",
        1e-3,
        10.0,
    ),
    ParamSpec("step_duration_min_s", float, 0.2, "minimum step duration T_s_min [s]", 1e-3, 10.0),
    ParamSpec("step_duration_max_s", float, 0.65, "maximum step duration T_s_max [s]", 1e-3, 10.0),
    ParamSpec("feasibility_margin_x_m", float, 0.005, "STA safety margin eps_x [m]", 0.0, 1.0),
    ParamSpec("feasibility_margin_y_m", float, 0.005, "STA safety margin eps_y [m]", 0.0, 1.0),
    ParamSpec(
        "zmp_velocity_max_mps", float, 1.5, "ZMP velocity bound v_z_max for STA [m/s]", 1e-3, 100.0
    ),
    ParamSpec(
        "swing_velocity_max_mps",
        float,
        1.0,
        "swing foot velocity bound v_sw_max for STA [m/s]",
        1e-3,
        100.0,
    ),
    ParamSpec(
        "footstep_weight",
        float,
        1e4,
        "weight mu of the footstep deviation in the IS-MPC cost [1/s^2]",
        1e-9,
        1e12,
    ),
    ParamSpec("swing_height_m", float, 0.05, "swing foot apex height [m]", 0.0, 1.0),
    ParamSpec(
        "divergence_threshold_m",
        float,
        0.5,
        "CoM-ZMP distance beyond which the walk counts as failed [m]",
        1e-3,
        100.0,
    ),
    ParamSpec(
        "walk_velocity_mps",
        list,
        [0.3, 0.0],
        "default walking velocity (vx, vy) for the candidate generator [m/s]",
        -5.0,
        5.0,
        length=2,
    ),
    ParamSpec(
        "max_step_yaw_rad",
        float,
        0.3,
        "per-step rotation limit |theta_j - theta_{j-1}| of the footstep orientations, "
        "planned before IS-MPC from the commanded yaw rate (a yaw rate is clamped to it over "
        "T_s); an external plan's footsteps must keep within it [rad]",
        0.0,
        1.0,
    ),
    ParamSpec(
        "tail_preview_s",
        float,
        3.0,
        "candidate footsteps are generated this far beyond the horizon [s]",
        0.0,
        60.0,
    ),
    ParamSpec(
        "sta_swing_time_bound",
        bool,
        True,
        "QP-STA bounds the single support by the swing foot's time to reach the footstep "
        "(eps_t = distance / v_sw_max); false keeps only T_s_min there",
    ),
    ParamSpec(
        "sta_first_interval_margin",
        bool,
        False,
        "each margin of QP-STA is the larger of eps and what QP-MPC cannot reach of F over "
        "its first sampling interval, where the ZMP starts at the state's and moves "
        "linearly (feasibility.first_interval_shrink); false: the paper's eps_x, eps_y",
    ),
    ParamSpec(
        "sta_adapt_next_step",
        bool,
        True,
        "when QP-STA has no feasible timing, the Sect. V-C rule also re-times the next "
        "step (its duration in [T_s_min, T_s_max]) so that F holds (x_u, y_u); false "
        "only lands as soon as allowed",
    ),
    ParamSpec("qp_backend", str, "daqp", "IS-MPC QP backend", choices=tuple(BACKENDS)),
    ParamSpec(
        "swing_profile",
        str,
        "speed_bound",
        "horizontal swing foot profile: 'speed_bound' moves at v_sw_max and waits above "
        "the footstep, 'cubic' lands on time with zero velocity (slower joints)",
        choices=("speed_bound", "cubic"),
    ),
)

_SPECS_BY_NAME = {spec.name: spec for spec in PARAM_SPECS}


@dataclass(frozen=True)
class RobotConfig:
    """Validated parameters of one robot and of its controllers (SI units throughout)."""

    robot_name: str
    mass_kg: float
    com_height_m: float
    gravity_mps2: float
    footprint_x_m: float
    footprint_y_m: float
    admissible_x_m: float
    admissible_y_m: float
    foot_separation_m: float
    sampling_time_s: float
    horizon_steps: int
    step_duration_s: float
    double_support_duration_s: float
    step_duration_min_s: float
    step_duration_max_s: float
    feasibility_margin_x_m: float
    feasibility_margin_y_m: float
    zmp_velocity_max_mps: float
    swing_velocity_max_mps: float
    footstep_weight: float
    swing_height_m: float
    divergence_threshold_m: float
    walk_velocity_mps: tuple[float, float]
    max_step_yaw_rad: float
    tail_preview_s: float
    sta_swing_time_bound: bool
    sta_first_interval_margin: bool
    qp_backend: str
    swing_profile: str
    sta_adapt_next_step: bool

    @property
    def eta(self) -> float:
        """LIP natural frequency eta = sqrt(g / z_c) [1/s]."""
        return math.sqrt(self.gravity_mps2 / self.com_height_m)

    @property
    def horizon_s(self) -> float:
        """Control horizon duration T_c = C delta [s]."""
        return self.horizon_steps * self.sampling_time_s

    @property
    def double_support_ratio(self) -> float:
        """Fixed ratio nu = T_ds / T_s of the candidate steps."""
        return self.double_support_duration_s / self.step_duration_s

    @property
    def single_support_duration_s(self) -> float:
        """Candidate single support duration T_ss = T_s - T_ds [s]."""
        return self.step_duration_s - self.double_support_duration_s

    @property
    def max_footsteps_in_horizon(self) -> int:
        """Upper bound on F, the number of footsteps landing inside the control horizon."""
        return int(math.ceil(self.horizon_s / self.step_duration_min_s)) + 1

    def replace(self, **changes: Any) -> RobotConfig:
        """Return a validated copy with some parameters changed."""
        values = self.as_dict()
        values.update(changes)
        return config_from_mapping(values)

    def as_dict(self) -> dict[str, Any]:
        """Plain dictionary of every parameter (lists for tuples), for JSON and ROS."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


def _coerce(spec: ParamSpec, value: Any) -> Any:
    if value is None:
        raise ConfigError(spec.name, value, "is missing")
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(spec.name, value, "must be true or false")
        return value
    if spec.kind is str:
        if not isinstance(value, str):
            raise ConfigError(spec.name, value, "must be a string")
        if spec.choices is not None and value not in spec.choices:
            raise ConfigError(spec.name, value, f"must be one of {', '.join(spec.choices)}")
        return value
    if spec.kind is list:
        if not isinstance(value, (list, tuple)) or (
            spec.length is not None and len(value) != spec.length
        ):
            raise ConfigError(spec.name, value, f"must be a list of {spec.length} numbers")
        items = tuple(_number(spec, v) for v in value)
        return items
    if spec.kind is int:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or (isinstance(value, float) and not value.is_integer())
        ):
            raise ConfigError(spec.name, value, "must be an integer")
        number = int(value)
        _check_range(spec, number)
        return number
    return _number(spec, value)


def _number(spec: ParamSpec, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(spec.name, value, "must be a number")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(spec.name, value, "must be finite")
    _check_range(spec, number)
    return number


def _check_range(spec: ParamSpec, number: float) -> None:
    if spec.minimum is not None and number < spec.minimum:
        raise ConfigError(spec.name, number, f"must be >= {spec.minimum:g}")
    if spec.maximum is not None and number > spec.maximum:
        raise ConfigError(spec.name, number, f"must be <= {spec.maximum:g}")


def config_from_mapping(values: Mapping[str, Any], *, strict: bool = True) -> RobotConfig:
    """Validate a mapping of parameters and build the frozen config.

    Args:
        values: parameter name -> value; missing keys take their documented defaults.
        strict: reject keys that are not parameters of ismpc_ros.

    Raises:
        ConfigError: naming the first offending key.

    """
    if strict:
        for key in values:
            if key not in _SPECS_BY_NAME:
                raise ConfigError(str(key), values[key], "is not a parameter of ismpc_ros")
    coerced = {
        spec.name: _coerce(spec, values.get(spec.name, spec.default)) for spec in PARAM_SPECS
    }
    if coerced["double_support_duration_s"] >= coerced["step_duration_s"]:
        raise ConfigError(
            "double_support_duration_s",
            coerced["double_support_duration_s"],
            "must be shorter than step_duration_s",
        )
    if coerced["step_duration_min_s"] > coerced["step_duration_max_s"]:
        raise ConfigError(
            "step_duration_min_s",
            coerced["step_duration_min_s"],
            f"must not exceed step_duration_max_s ({coerced['step_duration_max_s']:g})",
        )
    if not (
        coerced["step_duration_min_s"]
        <= coerced["step_duration_s"]
        <= coerced["step_duration_max_s"]
    ):
        raise ConfigError(
            "step_duration_s",
            coerced["step_duration_s"],
            "must lie within [step_duration_min_s, step_duration_max_s]",
        )
    return RobotConfig(**coerced)


def missing_parameters(values: Mapping[str, Any]) -> list[str]:
    """The robot parameters a mapping does not give, in declaration order."""
    return [spec.name for spec in PARAM_SPECS if spec.name not in values]


def load_config(path: str | Path, *, complete: bool = True) -> RobotConfig:
    """Load a params file in ROS 2 format (``<node>: ros__parameters: {...}``) or flat YAML.

    A robot's params file must give every parameter (``complete``): a missing key would
    silently take another robot's default (HRP-4's z_c for a NAO, say).

    Raises:
        ConfigError: the file is missing, unreadable, not YAML, incomplete, or holds an
            invalid parameter.

    """
    import yaml

    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError("params_file", str(path), "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("params_file", str(path), f"cannot be read as text: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError("params_file", str(path), f"is not valid YAML: {exc}") from None
    values = ros_parameters_of(document, str(path))
    missing = missing_parameters(values)
    if complete and missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise ConfigError(missing[0], None, f"is missing from {path}{more}")
    return config_from_mapping(values)


def ros_parameters_of(document: Any, source: str = "params") -> dict[str, Any]:
    """Extract the parameter mapping of a ROS 2 params document (all nodes merged)."""
    if not isinstance(document, dict):
        raise ConfigError("params_file", source, "must hold a YAML mapping")
    merged: dict[str, Any] = {}
    found = False
    for value in document.values():
        if isinstance(value, dict) and "ros__parameters" in value:
            found = True
            params = value["ros__parameters"]
            if not isinstance(params, dict):
                raise ConfigError("ros__parameters", params, "must be a mapping")
            merged.update(params)
    return merged if found else dict(document)
