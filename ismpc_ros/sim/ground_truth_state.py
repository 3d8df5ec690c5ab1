"""The controller's state from a body's ground truth: the CoM measured from the support sole.

What the offline body loop (``body_loop.py``) and the graph's ``ground_truth_state_node`` both
feed IS-MPC while there is no state estimator, one mechanism for both:

1. **Anchoring.** The world-frame ground truth carries every slip and landing error of the
   feet (2-3 mm per stance, tens of millimetres after 20 s), which the bridge, whose IK places
   the CoM relative to the feet only, cannot undo. So the CoM is measured relative to the
   body's support sole and placed where the plan has that sole (what kinematic odometry on a
   robot does): ``com + planned_sole_xy - body_sole_xy``. The support side and its planned
   position are those of the previous control cycle (the plan the body was commanded with);
   before the first cycle the world frame is used. With ``anchor_yaw`` (a walk that turns) the
   measurement is first turned about the support sole by the planned minus the measured yaw
   of that sole (``yaw_aligned``): the feet lose heading on the body (a few tenths of a degree
   a step), and the CoM's offset from the sole, read in axes turned by the accumulated error,
   would be placed beside the plan (1 cm after 12 deg). The CoM velocity turns with it. No
   yaws (a straight walk, or a measurement without sole yaws): position only, as before.
2. **Observer.** A LIP observer (``core/state_feedback.LipObserver``) blends that measurement
   into the LIP's prediction of t_k from the controller's state of t_{k-1} under the input it
   applied (the ZMP velocity): x_hat = x_pred + L (x_meas - x_pred), CoM position and velocity
   only; the ZMP column stays the controller's.

Use per control cycle: ``predict`` (or ``set_prediction``) with what the controller did over
[t_{k-1}, t_k) and ``set_support`` with the plan's support sole at t_{k-1} (and the soles'
yaws), then ``estimate`` with the body's ground truth of t_k. Pure numpy; no ROS, no MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..core.config import RobotConfig
from ..core.footsteps import LEFT, wrap_angle
from ..core.lip import LipModel
from ..core.simulation import initial_state
from ..core.state_feedback import LipObserver, ObserverConfig

#: the observer gains that walk the MuJoCo NAO (doc/simulator.md): above the LIP's contraction
#: bound 1 - exp(-eta delta) = 0.27
DEFAULT_OBSERVER_GAIN = 0.3


@dataclass(frozen=True)
class GroundTruth:
    """A body's ground truth at one instant (world frame, SI units).

    Attributes:
        com_position_m: whole-body CoM (3,).
        com_velocity_mps: its velocity (3,).
        left_sole_xy_m: the left sole frame's origin (x, y).
        right_sole_xy_m: the right sole frame's origin (x, y).
        sole_yaws_rad: the soles' yaws about the world z axis (left, right) [rad]; None: not
            measured (the measurement is then anchored in position only).
        heading: (side, yaw [rad]) of the sole whose measured yaw is the measurement frame's
            heading, when it is not the plan's support sole's of ``sole_yaws_rad`` (leg
            odometry's frame is anchored on the sole it last took as support); None: that one.

    """

    com_position_m: np.ndarray
    com_velocity_mps: np.ndarray
    left_sole_xy_m: np.ndarray
    right_sole_xy_m: np.ndarray
    sole_yaws_rad: tuple[float, float] | None = None
    heading: tuple[int, float] | None = None

    def sole_xy(self, side: int) -> np.ndarray:
        """The sole of a side (core.footsteps.LEFT or RIGHT), (x, y) [m]."""
        return self.left_sole_xy_m if side == LEFT else self.right_sole_xy_m

    def sole_yaw(self, side: int) -> float | None:
        """The measured yaw of a side's sole [rad] (None: not measured)."""
        if self.sole_yaws_rad is None:
            return None
        return float(self.sole_yaws_rad[0 if side == LEFT else 1])


def yaw_aligned(truth: GroundTruth, side: int | None, offset_rad: float) -> GroundTruth:
    """The measurement turned by offset_rad about the sole of ``side`` (None: unchanged).

    The CoM position about that sole and the CoM velocity; the soles stay where they are, so
    GroundTruthState.anchored then places the CoM where the plan has it relative to the
    support sole in position and yaw: com' = sole + R(offset) (com - sole), v' = R(offset) v.
    """
    if side is None or offset_rad == 0.0:
        return truth
    c, s = math.cos(offset_rad), math.sin(offset_rad)
    turn = np.array([[c, -s], [s, c]])
    sole = np.asarray(truth.sole_xy(side), dtype=float)[:2]
    com = np.array(truth.com_position_m, dtype=float)
    velocity = np.array(truth.com_velocity_mps, dtype=float)
    com[:2] = sole + turn @ (com[:2] - sole)
    velocity[:2] = turn @ velocity[:2]
    return replace(truth, com_position_m=com, com_velocity_mps=velocity)


class GroundTruthState:
    """The LIP state (2, 3) fed to IS-MPC from a body's ground truth (see the module)."""

    def __init__(
        self,
        config: RobotConfig,
        observer: ObserverConfig | None = None,
        initial: np.ndarray | None = None,
        anchor_on_support: bool = True,
        anchor_yaw: bool = False,
    ) -> None:
        self.config = config
        self.lip = LipModel(config.eta, config.mass_kg)
        start = initial_state(config) if initial is None else np.asarray(initial, dtype=float)
        gains = observer or ObserverConfig(DEFAULT_OBSERVER_GAIN, DEFAULT_OBSERVER_GAIN)
        self.observer = LipObserver(gains, self.lip, start)
        self.anchor_on_support = anchor_on_support
        #: with anchor_on_support, also turn the measurement so that the support sole has its
        #: planned yaw (see the module; a walk's owner sets it when the walk turns)
        self.anchor_yaw = anchor_yaw
        self.support_side: int | None = None
        self.support_xy = np.zeros(2)
        #: the plan's sole yaws (left, right) over the cycle that ends [rad]; None: not given
        self.planned_yaws: tuple[float, float] | None = None
        #: the latest estimate and the anchored measurement it was made from
        self.state = self.observer.state.copy()
        self.measured_com = np.zeros(3)

    def set_prediction(self, state: np.ndarray) -> None:
        """The LIP's prediction of the next instant, made elsewhere (a ClosedLoop's plant)."""
        self.observer.reset(state)

    def predict(self, state: np.ndarray, zmp_velocity_mps: np.ndarray, dt_s: float) -> np.ndarray:
        """Predict the next instant from the controller's state (2, 3) under its input."""
        self.observer.reset(state)
        return self.observer.predict(zmp_velocity_mps, dt_s)

    def set_support(
        self,
        side: int,
        planned_xy_m: np.ndarray,
        planned_yaws_rad: tuple[float, float] | np.ndarray | None = None,
    ) -> None:
        """The plan's support sole (side, where the plan has it) over the cycle that ends.

        ``planned_yaws_rad``: the plan's sole yaws (left, right) at the same instant [rad]
        (the reference's row of t_{k-1}), which ``anchor_yaw`` turns the measurement to.
        """
        self.support_side = int(side)
        self.support_xy = np.asarray(planned_xy_m, dtype=float)[:2].copy()
        if planned_yaws_rad is not None:
            left, right = (float(v) for v in planned_yaws_rad)
            self.planned_yaws = (left, right)

    def yaw_offset(self, truth: GroundTruth) -> float:
        """Planned minus measured yaw of the measurement frame's sole [rad], in [-pi, pi].

        0 without yaw anchoring, before the first cycle or without yaws (planned or measured).
        The sole is the support's, or ``truth.heading``'s.
        """
        if not (self.anchor_on_support and self.anchor_yaw) or self.support_side is None:
            return 0.0
        if self.planned_yaws is None:
            return 0.0
        if truth.heading is not None:
            side, measured = truth.heading[0], float(truth.heading[1])
        else:
            side, yaw = self.support_side, truth.sole_yaw(self.support_side)
            if yaw is None:
                return 0.0
            measured = yaw
        planned = self.planned_yaws[0 if side == LEFT else 1]
        return wrap_angle(planned - measured)

    def aligned(self, truth: GroundTruth) -> GroundTruth:
        """The measurement turned about the support sole by ``yaw_offset`` (or as it is)."""
        return yaw_aligned(truth, self.support_side, self.yaw_offset(truth))

    def anchored(self, truth: GroundTruth) -> np.ndarray:
        """The ground-truth CoM (3,) measured from the support sole, placed where it is planned.

        In position, and in yaw with ``anchor_yaw`` (``aligned``).
        """
        return self._placed(self.aligned(truth))

    def _placed(self, truth: GroundTruth) -> np.ndarray:
        """The CoM (3,) of a measurement placed by the support sole's planned position."""
        com = np.array(truth.com_position_m, dtype=float)
        if self.anchor_on_support and self.support_side is not None:
            com[:2] += self.support_xy - np.asarray(truth.sole_xy(self.support_side))[:2]
        return com

    def measure(self, truth: GroundTruth) -> tuple[np.ndarray, np.ndarray]:
        """The anchored CoM (3,) and its velocity (3,), turned as ``aligned`` turns them."""
        truth = self.aligned(truth)
        return self._placed(truth), np.asarray(truth.com_velocity_mps, dtype=float)

    def estimate(self, truth: GroundTruth) -> np.ndarray:
        """The state (2, 3) of this instant: the prediction corrected by the anchored CoM.

        Raises:
            ConfigError: a non-finite measurement (the estimate is then the prediction).

        """
        return self.correct(*self.measure(truth))

    def correct(self, com: np.ndarray, com_velocity: np.ndarray) -> np.ndarray:
        """The state (2, 3): the prediction corrected by a measurement ``measure`` made.

        Raises:
            ConfigError: a non-finite measurement (the estimate is then the prediction).

        """
        self.measured_com = np.array(com, dtype=float)
        velocity = np.asarray(com_velocity, dtype=float)
        self.state = self.observer.correct(self.measured_com[:2], velocity[:2])
        return self.state.copy()


def measurement_at(estimate: Any, t_s: float) -> GroundTruth:
    """A state estimate of an earlier instant carried forward to t_s by its velocity.

    ``estimate`` has ``t_s``, ``com_position_m``, ``com_velocity_mps``, ``left_sole_m`` and
    ``right_sole_m`` (robots/nao/leg_odometry.OdometryEstimate): the measurement the support
    anchoring and the observer take, as they take the ground truth.
    """
    lead = t_s - estimate.t_s
    return GroundTruth(
        estimate.com_position_m + lead * estimate.com_velocity_mps,
        estimate.com_velocity_mps,
        estimate.left_sole_m[:2],
        estimate.right_sole_m[:2],
    )
