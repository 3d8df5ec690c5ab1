"""ground_truth_state_node: the controller's ``com_state`` from a simulated body's ground truth.

The simulator's alternative to ``state_estimator_node``, for validation: the measurement of
t_k is the body's ground truth, the CoM (``ground_truth/com``, nav_msgs/Odometry) and the
soles (``ground_truth/soles``, geometry_msgs/PoseArray: l_sole, r_sole) of t_k, which the
simulator publishes at every control instant. The soles' orientations give their yaws
(``GroundTruth.sole_yaws_rad``), which a turning walk's measurement is turned by (the support
sole to its planned yaw, ``anchor_yaw``). What is done with it (support-anchored, the LIP
observer, one cycle per t_k) is ``anchored_state.AnchoredStateNode``'s. A ground truth of t_k
offered again (a lost message) makes the node publish its state of t_k again. Ground truth
between control instants is ignored.
"""

from __future__ import annotations

import math
from dataclasses import replace

from geometry_msgs.msg import Pose, PoseArray
from nav_msgs.msg import Odometry

from ismpc_ros.sim.ground_truth_state import GroundTruth
from msg_adapters.errors import check_floats
from msg_adapters.sensors import ground_truth_of
from msg_adapters.stamps import time_to_ns

from .anchored_state import AnchoredStateNode
from .common import CYCLE_QOS
from .lifecycle import run_managed


class GroundTruthStateNode(AnchoredStateNode):
    """Ground truth in, the controller's CoM state of every control instant out."""

    def __init__(self) -> None:
        super().__init__("ground_truth_state_node", "ground_truth", "ground truth")
        self.autostart_now()

    def configure_source(self) -> None:
        """The ground truth's subscriptions."""
        self.truths: dict[int, dict[str, object]] = {}
        guard, active = self.health.guard, self.when_active
        self.create_subscription(
            Odometry, "ground_truth/com", guard(active(self.on_com)), CYCLE_QOS
        )
        self.create_subscription(
            PoseArray, "ground_truth/soles", guard(active(self.on_soles)), CYCLE_QOS
        )

    def _truth(self, key: str, msg: Odometry | PoseArray) -> None:
        stamp = time_to_ns(msg.header.stamp)
        if stamp % self.delta_ns:
            return  # between control instants
        self.health.arrived("ground_truth")
        if self.republish(stamp) or stamp < self.next_ns:
            return
        self.truths.setdefault(stamp, {})[key] = msg
        self.process()

    def on_com(self, msg: Odometry) -> None:
        """The ground-truth CoM of an instant."""
        self._truth("com", msg)

    def on_soles(self, msg: PoseArray) -> None:
        """The ground-truth sole poses of an instant."""
        self._truth("soles", msg)

    def measurement_ready(self, t_ns: int) -> bool:
        """Both halves of the ground truth of t_ns have come."""
        return len(self.truths.get(t_ns, {})) == 2

    def measurement(self, t_ns: int) -> GroundTruth:
        """The ground truth of t_ns."""
        truth = self.truths[t_ns]
        soles = truth["soles"]
        measured = ground_truth_of(truth["com"], soles)[1]
        left, right = (sole_yaw(pose) for pose in soles.poses)
        return replace(measured, sole_yaws_rad=(left, right))

    def forget_before(self, t_ns: int) -> None:
        """Drop older ground truth."""
        for stamp in [s for s in self.truths if s < t_ns]:
            del self.truths[stamp]


def sole_yaw(pose: Pose) -> float:
    """A sole pose's yaw about the world z axis [rad]: its x axis's heading, in [-pi, pi].

    Raises:
        MessageError: an orientation that is not finite.

    """
    q = pose.orientation
    check_floats((q.x, q.y, q.z, q.w), "geometry_msgs/PoseArray poses[].orientation")
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def main(args: list[str] | None = None) -> int:
    """Console script ``ground_truth_state_node``; SIGINT and SIGTERM deactivate it first."""
    return run_managed(GroundTruthStateNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
