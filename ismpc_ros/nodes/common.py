"""What every node shares: parameters from the params file, QoS, cycle bookkeeping, main()."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ismpc_ros.core.config import PARAM_SPECS, RobotConfig, config_from_mapping
from ismpc_ros.core.errors import ConfigError
from msg_adapters.stamps import serialized_stamp_ns

#: the QoS of every per-cycle topic: nothing may be lost, a burst of cycles is buffered
CYCLE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE,
                       history=HistoryPolicy.KEEP_LAST, depth=100)
#: inputs that must reach late joiners (footstep plans, scheduled pushes)
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=10)


class NodeConfigError(SystemExit):
    """Start-up failure of a node: an invalid parameter (exit code 2)."""


def declare_robot_config(node: Node) -> RobotConfig:
    """Declare every robot parameter (description, range, default) and build the config.

    Raises:
        NodeConfigError: after logging which key is wrong and why.

    """
    values: dict[str, Any] = {}
    for spec in PARAM_SPECS:
        descriptor = ParameterDescriptor(description=spec.description)
        if spec.kind is float and spec.minimum is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)]
        elif spec.kind is int and spec.minimum is not None:
            descriptor.integer_range = [IntegerRange(
                from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
        default = list(spec.default) if spec.kind is list else spec.default
        if spec.kind is float:
            default = float(default)
        values[spec.name] = _declare(node, spec.name, default, descriptor)
    try:
        return config_from_mapping(values)
    except ConfigError as exc:
        node.get_logger().fatal(f"invalid parameters: {exc}")
        raise NodeConfigError(2) from None


def declare_float_parameter(node: Node, name: str, default: float, low: float, high: float,
                            description: str) -> float:
    """Declare a node-specific float parameter with its description and range; its value.

    Raises:
        NodeConfigError: after logging which key is wrong and why.

    """
    descriptor = ParameterDescriptor(description=description, floating_point_range=[
        FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)])
    return float(_declare(node, name, float(default), descriptor))


def _declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
    """Declare one parameter; its value, or NodeConfigError after logging what was wrong."""
    try:
        node.declare_parameter(name, default, descriptor)
    except Exception as exc:  # noqa: BLE001 - rclpy raises several types for bad values
        node.get_logger().fatal(f"invalid parameters: parameter '{name}': {exc}")
        raise NodeConfigError(2) from None
    return node.get_parameter(name).value


class CycleTimer:
    """Wall-clock cost of each control cycle, and deadline misses against the period."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.samples_s: list[float] = []
        self.misses = 0
        self._started: float | None = None

    def start(self) -> None:
        """Mark the beginning of a cycle's work."""
        self._started = time.perf_counter()

    def stop(self) -> float:
        """Mark its end; returns the cycle's cost [s]."""
        if self._started is None:
            return 0.0
        elapsed = time.perf_counter() - self._started
        self._started = None
        self.samples_s.append(elapsed)
        if elapsed > self.period_s:
            self.misses += 1
        return elapsed

    def summary(self) -> dict[str, Any]:
        """Median, p99 and max cost [ms], cycles and deadline misses."""
        if not self.samples_s:
            return {"cycles": 0, "deadline_misses": self.misses}
        ms = np.asarray(self.samples_s[-5000:]) * 1e3
        return {"cycles": len(self.samples_s), "deadline_misses": self.misses,
                "cycle_ms_median": round(float(np.median(ms)), 4),
                "cycle_ms_p99": round(float(np.percentile(ms, 99)), 4),
                "cycle_ms_max": round(float(np.max(ms)), 4)}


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
        ready = sorted(s for s, got in self._by_stamp.items()
                       if all(n in got for n in self.names))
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


def run(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy boilerplate: init, spin one node, shut down cleanly; returns the exit code."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    code = 0
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok() and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.1)
    except NodeConfigError as exc:
        code = int(exc.code or 2)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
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

    stamp_ns = staticmethod(serialized_stamp_ns)

    def decode(self, data: bytes):
        """The FootstepPlan of a serialized timed plan (the cached one when unchanged).

        Raises:
            PlanError: the plan is malformed.

        """
        key = data[12:]
        if key != self._key:
            from msg_adapters.plans import cdr_to_plan

            self._plan = cdr_to_plan(data)
            self._key = key
        return self._plan
