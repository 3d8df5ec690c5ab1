"""What every node shares: parameters from the params file, QoS, cycle bookkeeping, main()."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ismpc_ros.core.config import PARAM_SPECS, RobotConfig, config_from_mapping
from ismpc_ros.core.errors import ConfigError

#: the QoS of every per-cycle topic: nothing may be lost, a burst of cycles is buffered
CYCLE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)
#: inputs that must reach late joiners (footstep plans, scheduled pushes)
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
)


class NodeConfigError(SystemExit):
    """Start-up failure of a node: an invalid parameter (exit code 2)."""


#: parameters of the package's nodes beyond the robot's (a params file for ``/**`` may hold
#: those of every node; anything else is a typo and refused)
NODE_PARAMETERS = frozenset(
    {
        "use_sim_time",
        "wait_for_adapted_timing",
        "sta_enabled",
        "markers_every",
        "duration_s",
        "resend_period_s",
        "real_time_factor",
        "min_subscribers",
        "command_rate_hz",
        "com_height_offset_m",
        "stiffness",
        "stiffness_ramp_s",
        "urdf_path",
        "watchdog_periods",
        "stall_hold_s",
        "autostart",
        # nao_bridge_node on a simulated body
        "continuous_reference",
        "com_correction_gain",
        "send_ahead",
        "extrapolate_s",
        # gait_generator_node
        "reference_preview_steps",
        # the real-time path: nao_bridge_node and the state sources
        "realtime_priority",
        "max_reference_clock_offset_s",
        # nao_sim_node
        "min_sensor_subscribers",
        "stamp_clock",
        "friction",
        "imu_gyro_noise_radps",
        "imu_accel_noise_mps2",
        "imu_orientation_noise_rad",
        "seed",
        "pendulum_mass_kg",
        "pendulum_length_m",
        "pendulum_angle_deg",
        "pendulum_direction_deg",
        "pendulum_time_s",
        "fall_tilt_deg",
        "fall_height_m",
        "settle_s",
        "wrench_point_m",
        # state_estimator_node
        "support_switch_fraction",
        "velocity_smoothing",
        "tilt_time_constant_s",
        "velocity_fusion_time_constant_s",
        "cycle_clock",
        "wait_for_stiffness",
        # ground_truth_state_node
        "observer_gain",
        "anchor_on_support",
        "anchor_yaw",
    }
)
#: a stalled input the cycle can do without (STA's adapted timing) is waited for at least this
#: many periods, and at least FALLBACK_MIN_S, before the cycle goes on without it: the ERROR
#: comes after watchdog_periods (2), the change of behaviour only when the input is clearly
#: gone, not when a loaded machine makes it late (a paced HRP-4 graph on two busy cores saw
#: state -> reference latencies of 80 ms median, 490 ms max)
FALLBACK_PERIODS = 10.0
FALLBACK_MIN_S = 1.0


def fallback_after_s(watchdog_periods: float, period_s: float) -> float:
    """How long a stalled optional input is waited for before going on without it [s]."""
    return max(max(watchdog_periods, FALLBACK_PERIODS) * period_s, FALLBACK_MIN_S)


#: the robot whose parameters are the declared defaults
DEFAULT_ROBOT = next(spec.default for spec in PARAM_SPECS if spec.name == "robot_name")


def _fatal(node: Node, message: str) -> NodeConfigError:
    node.get_logger().fatal(f"invalid parameters: {message}")
    return NodeConfigError(2)


def parameter_overrides(node: Node) -> dict[str, Parameter]:
    """The values given on the command line or in params files (rclpy keeps them privately)."""
    return getattr(node, "_parameter_overrides", {})


def _accept_integer_literals(node: Node, name: str, kind: type) -> None:
    """Let an integer literal (``mass_kg: 5``) stand for a double parameter."""
    overrides = parameter_overrides(node)
    given = overrides.get(name)
    if given is None:
        return
    if kind is float and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    elif kind is list and given.type_ == Parameter.Type.INTEGER_ARRAY:
        overrides[name] = Parameter(
            name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in given.value]
        )


def declare_robot_config(node: Node) -> RobotConfig:
    """Declare every robot parameter (read-only, with description and range) and build the config.

    A params file must give every robot parameter (a missing key is an error naming it); a
    node started without any says which robot it assumes.

    Raises:
        NodeConfigError: after logging which key is wrong and why.

    """
    overrides = parameter_overrides(node)
    names = [spec.name for spec in PARAM_SPECS]
    missing = [name for name in names if name not in overrides]
    if len(missing) == len(names):
        node.get_logger().warn(
            f"no robot parameters given (no --params-file): assuming robot '{DEFAULT_ROBOT}' "
            "with the declared defaults"
        )
    elif missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise _fatal(node, f"parameter '{missing[0]}' is missing from the params file{more}")
    values: dict[str, Any] = {}
    for spec in PARAM_SPECS:
        descriptor = ParameterDescriptor(description=spec.description, read_only=True)
        if spec.kind is float and spec.minimum is not None:
            descriptor.floating_point_range = [
                FloatingPointRange(
                    from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0
                )
            ]
        elif spec.kind is int and spec.minimum is not None:
            descriptor.integer_range = [
                IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)
            ]
        default = list(spec.default) if spec.kind is list else spec.default
        if spec.kind is float:
            default = float(default)
        elif spec.kind is list:
            default = [float(v) for v in default]
        _accept_integer_literals(node, spec.name, spec.kind)
        values[spec.name] = _declare(node, spec.name, default, descriptor)
    try:
        return config_from_mapping(values)
    except ConfigError as exc:
        raise _fatal(node, str(exc)) from None


def declare_float_parameter(
    node: Node, name: str, default: float, low: float, high: float, description: str
) -> float:
    """Declare a node-specific float parameter (read-only, ranged); its value.

    Raises:
        NodeConfigError: after logging which key is wrong and why.

    """
    descriptor = ParameterDescriptor(
        description=description,
        read_only=True,
        floating_point_range=[
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ],
    )
    _accept_integer_literals(node, name, float)
    return float(_declare(node, name, float(default), descriptor))


def declare_watchdog_periods(node: Node, what: str = "an input", unit: str = "control") -> float:
    """The ``watchdog_periods`` parameter every node has: periods before an input is stalled.

    ``what`` names the watched input in the description; ``unit`` the period ("control", or
    "gait" for the bridge).
    """
    return declare_float_parameter(
        node,
        "watchdog_periods",
        2.0,
        1.0,
        1000.0,
        f"{unit} periods without {what} before it counts as stalled (ERROR)",
    )


def declare_parameter(
    node: Node,
    name: str,
    default: bool | int | str,
    description: str,
    low: int | None = None,
    high: int | None = None,
) -> Any:
    """Declare a node-specific bool, int or string parameter (read-only); its value.

    Raises:
        NodeConfigError: after logging which key is wrong and why.

    """
    descriptor = ParameterDescriptor(description=description, read_only=True)
    if low is not None and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    return _declare(node, name, default, descriptor)


def _declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
    """Declare one parameter; its value, or NodeConfigError after logging what was wrong."""
    try:
        node.declare_parameter(name, default, descriptor)
    except Exception as exc:  # noqa: BLE001 - rclpy raises several types for bad values
        raise _fatal(node, f"parameter '{name}': {exc}") from None
    return node.get_parameter(name).value


def declare_realtime_priority(node: Node) -> int:
    """Declare ``realtime_priority`` and put the node's process under it (0: left alone).

    SCHED_FIFO for every thread (nodes/realtime.py), for the nodes on the real-time path (the
    bridge, the state sources). Refused (no CAP_SYS_NICE or rtprio limit): one WARN line, and
    the node runs on at its normal priority. Returns the priority in effect (0: none).
    """
    from .realtime import MAX_PRIORITY, set_realtime_priority

    priority = int(
        declare_parameter(
            node,
            "realtime_priority",
            0,
            "SCHED_FIFO priority of this node's threads, for a robot's real-time path "
            "(0: normal scheduling)",
            0,
            MAX_PRIORITY,
        )
    )
    if priority == 0:
        return 0
    refused = set_realtime_priority(priority)
    if refused is not None:
        node.get_logger().warning(f"realtime_priority {priority}: {refused}; normal priority")
        return 0
    node.get_logger().info(f"real-time scheduling: SCHED_FIFO priority {priority}")
    return priority


def check_unknown_parameters(node: Node) -> None:
    """Refuse a parameter that no node of the package declares (a typo in a params file).

    Raises:
        NodeConfigError: naming the key.

    """
    known = {spec.name for spec in PARAM_SPECS} | NODE_PARAMETERS
    for name in parameter_overrides(node):
        if name not in known and not node.has_parameter(name):
            raise _fatal(node, f"parameter '{name}' is not a parameter of ismpc_ros")


class CycleInputs:
    """Messages of one control cycle, keyed by their stamp [ns], until every input is there."""

    def __init__(self, names: Iterable[str]) -> None:
        self.names = tuple(names)
        self._by_stamp: dict[int, dict[str, Any]] = {}

    def offer(self, name: str, stamp_ns: int, msg: Any) -> None:
        """Store an input of the cycle stamped stamp_ns."""
        self._by_stamp.setdefault(stamp_ns, {})[name] = msg

    def fill_missing(self, name: str, value: Any, stamp_ns: int | None = None) -> None:
        """Give `name` a default in every buffered cycle (or only in stamp_ns) that lacks it."""
        for stamp, got in self._by_stamp.items():
            if stamp_ns is None or stamp == stamp_ns:
                got.setdefault(name, value)

    def complete(self) -> list[tuple[int, dict[str, Any]]]:
        """The cycles whose inputs are all there, oldest first (removed from the buffer)."""
        ready = sorted(s for s, got in self._by_stamp.items() if all(n in got for n in self.names))
        return [(s, self._by_stamp.pop(s)) for s in ready]

    def drop_before(self, stamp_ns: int) -> int:
        """Forget incomplete cycles older than stamp_ns; returns how many were dropped."""
        old = [s for s in self._by_stamp if s < stamp_ns]
        for s in old:
            del self._by_stamp[s]
        return len(old)


def make_executor(context=None):
    """The events executor of rclpy (cheaper per message) when available."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)


def run(
    node_factory: Callable[[], Node], args: list[str] | None = None, own_signals: bool = False
) -> int:
    """rclpy boilerplate: init, spin one node, shut down cleanly; returns the exit code.

    An unreadable params file or an invalid parameter is one line on stderr and exit code 2.
    With ``own_signals`` rclpy installs no signal handler (its own shuts the context down at
    once): SIGINT and SIGTERM only end the spin, so that ``destroy_node`` still publishes on a
    live context (the NAO bridge's stiffness ramp down), then the context is shut down.
    """
    try:
        rclpy.init(
            args=args if args is not None else sys.argv,
            signal_handler_options=SignalHandlerOptions.NO if own_signals else None,
        )
    except Exception as exc:  # noqa: BLE001 - rcl's parse errors are RCLError (RuntimeError)
        detail = str(exc).split(", at ")[0]
        print(f"error: {detail}", file=sys.stderr)
        return 2
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)  # a second signal during the shutdown changes nothing

    previous = (
        {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        if own_signals
        else {}
    )
    node = None
    code = 0
    try:
        node = node_factory()
        check_unknown_parameters(node)
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok() and not stop and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.1)
    except NodeConfigError as exc:
        code = int(exc.code or 2)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


class TimedPlanDecoder:
    """Timed plans received serialized; decoded only when they differ from the last one.

    Between two landings the timed plan of consecutive cycles differs only by its header stamp,
    so the serialized bytes after the stamp are compared (in C) and the decoded FootstepPlan is
    reused: no deserialization, no conversion, and the same plan object for the controller's
    per-plan caches. A changed plan is read directly from its bytes (msg_adapters.cdr).
    """

    def __init__(self) -> None:
        self._key: bytes | None = None
        self._plan = None

    def decode(self, data: bytes, time_offset_ns: int = 0):
        """The FootstepPlan of a serialized timed plan (the cached one when unchanged).

        Footstep times are the stamps less time_offset_ns (the walk's origin, fixed in a walk).

        Raises:
            PlanError: the plan is malformed.

        """
        key = data[12:]
        if key != self._key:
            from msg_adapters.plans import cdr_to_plan

            self._plan = cdr_to_plan(data, time_offset_ns)
            self._key = key
        return self._plan
