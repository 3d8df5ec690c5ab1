"""lifecycle_supervisor: drive managed nodes through their lifecycle over lifecycle_msgs services.

    lifecycle_supervisor NODE [NODE ...] [--timeout S] [--[no-]stop-walk] [--stop-timeout S]
        [--ros-args ...]

Waits for every node's ``<node>/change_state`` and ``<node>/get_state`` services, configures
every node (in the order given), activates every node (in the order given), then waits. On
SIGINT or SIGTERM it first stops the walk, when a ``footstep_plan_node`` is among the nodes
(``--stop-walk``, on by default then) and active: it publishes the reason on ``walk_stop``
(latched) and waits, at most ``--stop-timeout`` s, until the plan node's latched
``walk_state`` says ``standing`` (the swing foot landed, the feet closed, the standing ramp
over), the chain running meanwhile. Then it deactivates the active nodes in the reverse order
(give them in the order bridge, footstep plan, STA, gait generator, state source: the state
source, activated last, is deactivated first and the cycles end; the bridge's stiffness ramp
down comes last), cleans them up (reverse order again) and exits 0. A walk that did not stand
in time is an error line, but the nodes are deactivated all the same (exit 1).

A transition that fails, or a service that does not answer within ``--timeout``, is one line on
stderr (``error: ...``) and exit code 1; whatever was already configured or activated is then
taken back down. A bad command line is exit code 2. Each transition is asked only of a node in
the state it starts from (a node already active is not activated again); a node that has gone
away while stopping (a Ctrl-C reaches every process of a launch: a managed node deactivates
itself when it leaves) is a warning only.

The same as a Python API, for tools that own an rclpy node::

    supervisor = Supervisor(node, ["nao_bridge_node"], timeout_s=30.0)
    supervisor.start()  # wait_for_services(), configure_all(), activate_all()
    ...
    supervisor.stop()  # deactivate_all() (stop_walk() first), cleanup_all()

Its calls spin the node (on ``executor``, by default one of its own): the node must not be
spun by another thread meanwhile. See ``doc/lifecycle.md``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String

from ismpc_ros.nodes.common import LATCHED_QOS
from ismpc_ros.nodes.lifecycle import WALK_STATE_QOS, WALK_STATE_TOPIC
from ismpc_ros.nodes.walk_clock import WALK_STOP_TOPIC

#: seconds to wait for the services, and for each answer, unless told (the bridge's
#: deactivate takes its stiffness_ramp_s, 1 s by default, plus at most 0.5 s)
DEFAULT_TIMEOUT_S = 30.0
#: how long a get_state request goes unanswered before it is asked again [s] (see Supervisor.state)
GET_STATE_RESEND_S = 1.0
#: seconds the walk is given to land and stand after walk_stop, unless told (a step, the
#: closing step and the standing ramp: about 2 s for NAO and HRP-4, more on a loaded machine)
DEFAULT_STOP_TIMEOUT_S = 10.0
#: the node whose walk_state the stop waits for (its last name component)
PLAN_NODE = "footstep_plan_node"
#: what the supervisor's walk_stop says
STOP_REASON = "supervisor: deactivating"
#: while waiting for the walk to stand, the plan node's state is checked this often [s]
STATE_CHECK_S = 0.5

#: transition name -> (the state it starts from, its id); shutdown has one id per state
TRANSITIONS = {
    "configure": ("unconfigured", Transition.TRANSITION_CONFIGURE),
    "activate": ("inactive", Transition.TRANSITION_ACTIVATE),
    "deactivate": ("active", Transition.TRANSITION_DEACTIVATE),
    "cleanup": ("inactive", Transition.TRANSITION_CLEANUP),
}
SHUTDOWN_IDS = {
    "unconfigured": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
    "inactive": Transition.TRANSITION_INACTIVE_SHUTDOWN,
    "active": Transition.TRANSITION_ACTIVE_SHUTDOWN,
}
#: the states a node has once the transition is done (it is then skipped)
DONE_STATES = {
    "configure": ("inactive", "active"),
    "activate": ("active",),
    "deactivate": ("inactive", "unconfigured", "finalized"),
    "cleanup": ("unconfigured", "finalized"),
    "shutdown": ("finalized",),
}


def beside(node_name: str, topic: str) -> str:
    """The topic in the namespace of a node name (relative when the name has none)."""
    namespace = node_name.rpartition("/")[0]
    return f"{namespace}/{topic}" if namespace else topic


class TransitionError(RuntimeError):
    """A transition failed, was refused, or its node did not answer in time."""


class NodeGone(TransitionError):
    """A node's lifecycle services are not (or no longer) there."""


class Interrupted(RuntimeError):
    """The supervisor was told to stop (SIGINT or SIGTERM) while it waited."""


class Supervisor:
    """Lifecycle transitions of named nodes, over their ``change_state`` / ``get_state``."""

    def __init__(
        self,
        node: Node,
        names: Sequence[str],
        timeout_s: float = DEFAULT_TIMEOUT_S,
        executor: Any = None,
        interrupted: Callable[[], bool] | None = None,
        stop_walk: bool | None = None,
        stop_timeout_s: float = DEFAULT_STOP_TIMEOUT_S,
    ) -> None:
        """Clients for each node name (relative names resolve in ``node``'s namespace).

        interrupted: polled while waiting; when it returns true the wait raises Interrupted.
        stop_walk: stop the walk before deactivating (None: when a footstep_plan_node is
        among the names); stop_timeout_s bounds the wait for ``standing``.
        """
        if not names:
            raise ValueError("no node to supervise")
        self.node = node
        self.names = list(names)
        self.timeout_s = float(timeout_s)
        self.interrupted = interrupted
        #: the footstep plan node among the names (its walk_state is waited for), or None
        self.plan_node = next(
            (name for name in self.names if name.rsplit("/", 1)[-1] == PLAN_NODE), None
        )
        self.stop_walk_first = self.plan_node is not None if stop_walk is None else stop_walk
        self.stop_timeout_s = float(stop_timeout_s)
        #: get_state requests asked again for want of an answer (see state)
        self.resent = 0
        if executor is None:
            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
        self.executor = executor
        self._change = {
            name: node.create_client(ChangeState, f"{name}/change_state") for name in self.names
        }
        self._get = {
            name: node.create_client(GetState, f"{name}/get_state") for name in self.names
        }

    # --- one node ---------------------------------------------------------------------------
    def wait_for_services(self) -> None:
        """Wait until every node's lifecycle services are there.

        Raises:
            NodeGone: naming the nodes still missing after the timeout.

        """
        deadline = time.monotonic() + self.timeout_s
        while True:
            missing = [
                name
                for name in self.names
                if not (
                    self._change[name].service_is_ready() and self._get[name].service_is_ready()
                )
            ]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise NodeGone(
                    f"no lifecycle services of {', '.join(missing)} after {self.timeout_s:g} s "
                    "(not started, not a managed node, or another name or domain)"
                )
            self._check_interrupted()
            self.executor.spin_once(timeout_sec=0.05)

    def state(self, name: str) -> str:
        """The node's current state label (unconfigured, inactive, active, finalized, ...).

        The query is asked again every GET_STATE_RESEND_S without an answer (it changes
        nothing): Fast DDS may take a first request before the client's reply reader is
        matched, and then drops the reply ("failed to send response (timeout)" in the node's
        log), which a single request would wait out to the timeout.
        """
        response = self._call(
            name, self._get[name], GetState.Request(), "get_state", GET_STATE_RESEND_S
        )
        return response.current_state.label

    def transition(self, name: str, transition: str) -> bool:
        """Ask one node for a transition when its state has it; False when already done.

        Raises:
            TransitionError: the node is in a state without it, refused it, or did not answer.

        """
        state = self.state(name)
        if state in DONE_STATES[transition]:
            return False
        if transition == "shutdown":
            if state not in SHUTDOWN_IDS:
                raise TransitionError(f"{name}: cannot shut down from state {state}")
            transition_id = SHUTDOWN_IDS[state]
        else:
            start, transition_id = TRANSITIONS[transition]
            if state != start:
                raise TransitionError(
                    f"{name}: cannot {transition} from state {state} (it needs {start})"
                )
        request = ChangeState.Request(transition=Transition(id=transition_id))
        response = self._call(name, self._change[name], request, transition)
        if not response.success:
            now = self._state_or_unknown(name)
            raise TransitionError(
                f"{name}: {transition} failed (now {now}; the node's log says why)"
            )
        self.node.get_logger().info(f"{name}: {transition} done")
        return True

    # --- every node -------------------------------------------------------------------------
    def configure_all(self) -> None:
        """Configure every node, in the order given (an already configured one is skipped)."""
        for name in self.names:
            self._check_interrupted()
            self.transition(name, "configure")

    def activate_all(self) -> None:
        """Activate every node, in the order given (the bridge first, its producers after)."""
        for name in self.names:
            self._check_interrupted()
            self.transition(name, "activate")

    def deactivate_all(self) -> None:
        """Stop the walk (stop_walk), then deactivate every active node, in the reverse order.

        The nodes are deactivated even when the walk did not stand in time.

        Raises:
            TransitionError: the first failure (the stop's, or a deactivate's), once all
                were tried.

        """
        failures = []
        try:
            self.stop_walk()
        except TransitionError as exc:
            self.node.get_logger().error(str(exc))
            failures.append(exc)
        try:
            self._each_reversed("deactivate")
        except TransitionError as exc:
            failures.append(exc)
        if failures:
            raise failures[0]

    def stop_walk(self) -> bool:
        """Ask the walk to stop (walk_stop) and wait until the plan node's walk_state is standing.

        Done only when stopping is on and the footstep plan node is Active (an inactive one
        takes no input, and runs no cycle that could land). The chain must be running: the
        nodes are deactivated after this. Returns True when the walk was stopped and stands,
        False when there was nothing to stop (stopping off, no plan node, not active, gone).

        Raises:
            TransitionError: not standing within ``stop_timeout_s``.

        """
        name = self.plan_node
        if not self.stop_walk_first or name is None:
            return False
        try:
            state = self.state(name)
        except TransitionError as exc:
            self.node.get_logger().warn(f"{exc}: the walk is not stopped")
            return False
        if state != "active":
            self.node.get_logger().info(f"{name} is {state}: no walk to stop")
            return False
        heard: list[str] = []
        pub = self.node.create_publisher(String, beside(name, WALK_STOP_TOPIC), LATCHED_QOS)
        sub = self.node.create_subscription(
            String,
            beside(name, WALK_STATE_TOPIC),
            lambda msg: heard.append(msg.data),
            WALK_STATE_QOS,
        )
        try:
            pub.publish(String(data=STOP_REASON))
            self.node.get_logger().info(
                f"walk_stop sent: waiting (at most {self.stop_timeout_s:g} s) for {name} to stand"
            )
            start = time.monotonic()
            deadline = start + self.stop_timeout_s
            next_check = start + STATE_CHECK_S
            while not heard or heard[-1] != "standing":
                now = time.monotonic()
                if now > deadline:
                    raise TransitionError(
                        f"{name}: not standing {self.stop_timeout_s:g} s after walk_stop "
                        f"(walk_state {heard[-1] if heard else 'not heard'}); deactivating "
                        "anyway"
                    )
                if now > next_check:
                    next_check = now + STATE_CHECK_S
                    try:
                        state = self.state(name)
                    except TransitionError as exc:
                        self.node.get_logger().warn(f"{exc}: the walk stop is not waited for")
                        return False
                    if state != "active":
                        self.node.get_logger().warn(
                            f"{name} became {state} while stopping: not waited for"
                        )
                        return False
                self.executor.spin_once(timeout_sec=0.05)
            self.node.get_logger().info(f"{name}: standing")
            return True
        finally:
            self.node.destroy_subscription(sub)
            # a latched stop left behind would stop the next walk of a reconfigured node
            self.node.destroy_publisher(pub)

    def cleanup_all(self) -> None:
        """Clean every inactive node up, in the reverse order."""
        self._each_reversed("cleanup")

    def shutdown_all(self) -> None:
        """Deactivate, then shut every node down (Finalized: the nodes' processes end)."""
        self.deactivate_all()
        self._each_reversed("shutdown")

    def start(self) -> None:
        """Wait for the services, configure all, activate all; on failure, take them down.

        Raises:
            TransitionError: the first failure (after the nodes were stopped again).
            Interrupted: told to stop meanwhile (nothing is taken down: call stop()).

        """
        self.wait_for_services()
        try:
            self.configure_all()
            self.activate_all()
        except TransitionError:
            try:
                self.stop()
            except (TransitionError, Interrupted) as exc:
                self.node.get_logger().error(f"while taking the nodes down again: {exc}")
            raise

    def stop(self) -> None:
        """Stop the walk, deactivate, then clean up every node, each in the reverse order.

        Every node is tried even when one fails; a node that has gone away is a warning.

        Raises:
            TransitionError: the first failure, once every node was tried.

        """
        failures = []
        for step in (self.deactivate_all, self.cleanup_all):
            try:
                step()
            except TransitionError as exc:
                failures.append(exc)
        if failures:
            raise failures[0]

    # --- internals --------------------------------------------------------------------------
    def _each_reversed(self, transition: str) -> None:
        """One transition for every node, last given first; all tried, the first error raised."""
        failures = []
        for name in reversed(self.names):
            try:
                self.transition(name, transition)
            except NodeGone as exc:
                if transition in ("deactivate", "cleanup", "shutdown"):
                    self.node.get_logger().warn(f"{exc}: skipped ({transition})")
                else:
                    failures.append(exc)
            except TransitionError as exc:
                self.node.get_logger().error(str(exc))
                failures.append(exc)
        if failures:
            raise failures[0]

    def _call(
        self, name: str, client: Any, request: Any, what: str, resend_s: float | None = None
    ) -> Any:
        """One service call, waited for at most the timeout (spinning the node meanwhile).

        resend_s: for a request that changes nothing, ask again after that long without an
        answer (the earlier request dropped: its late answer is not waited for).
        """
        if not client.service_is_ready():
            raise NodeGone(f"{name} is gone (no {client.srv_name} service)")
        future = client.call_async(request)
        now = time.monotonic()
        deadline = now + self.timeout_s
        resend_at = None if resend_s is None else now + resend_s
        while not future.done():
            now = time.monotonic()
            if now > deadline:
                client.remove_pending_request(future)
                raise TransitionError(f"{name}: no answer to {what} within {self.timeout_s:g} s")
            if resend_at is not None and now > resend_at:
                client.remove_pending_request(future)
                future = client.call_async(request)
                resend_at = now + resend_s
                self.resent += 1
            if not client.service_is_ready():
                client.remove_pending_request(future)
                raise NodeGone(f"{name} went away during {what}")
            self.executor.spin_once(timeout_sec=0.05)
        response = future.result()
        if response is None:
            raise TransitionError(f"{name}: {what} failed: {future.exception()}")
        return response

    def _state_or_unknown(self, name: str) -> str:
        try:
            return self.state(name)
        except TransitionError:
            return "unknown"

    def _check_interrupted(self) -> None:
        if self.interrupted is not None and self.interrupted():
            raise Interrupted("told to stop")


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The command line (ROS arguments removed)."""
    parser = argparse.ArgumentParser(
        prog="lifecycle_supervisor",
        description=(
            "Configure and activate managed nodes (in the order given), wait, and on SIGINT or "
            "SIGTERM deactivate and clean them up in the reverse order."
        ),
    )
    parser.add_argument(
        "nodes",
        nargs="+",
        metavar="NODE",
        help="node names, in activation order (the bridge first, then the controllers)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help="seconds to wait for the services and for each transition (default %(default)g)",
    )
    parser.add_argument(
        "--stop-walk",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="before deactivating, publish walk_stop and wait until the footstep plan node's "
        "walk_state is standing (default: on when footstep_plan_node is among the nodes)",
    )
    parser.add_argument(
        "--stop-timeout",
        type=float,
        default=DEFAULT_STOP_TIMEOUT_S,
        metavar="S",
        help="seconds the walk is given to land and stand (default %(default)g)",
    )
    parsed = parser.parse_args(argv)
    for option in ("timeout", "stop_timeout"):
        value = getattr(parsed, option)
        if not 0.0 < value <= 3600.0:
            flag = "--" + option.replace("_", "-")
            parser.error(f"{flag} must be in (0, 3600] s, not {value:g}")
    return parsed


def main(args: list[str] | None = None) -> int:
    """Console script ``lifecycle_supervisor``; returns the exit code."""
    argv = list(sys.argv if args is None else args)
    options = parse_args(remove_ros_args(args=argv)[1:])
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's parse errors are RCLError (RuntimeError)
        print(f"error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)  # a second signal while stopping changes nothing

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = rclpy.create_node("lifecycle_supervisor")
    supervisor = Supervisor(
        node,
        options.nodes,
        options.timeout,
        interrupted=lambda: bool(stop),
        stop_walk=options.stop_walk,
        stop_timeout_s=options.stop_timeout,
    )
    code = 0
    try:
        try:
            supervisor.start()
            node.get_logger().info(f"active: {', '.join(options.nodes)} (Ctrl-C stops them)")
            while not stop and rclpy.ok():
                supervisor.executor.spin_once(timeout_sec=0.1)
        except Interrupted:
            pass
        node.get_logger().info(
            "stopping: "
            + ("the walk, then " if supervisor.stop_walk_first else "")
            + "deactivate, then cleanup, in the reverse order"
        )
        supervisor.stop()
    except TransitionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
