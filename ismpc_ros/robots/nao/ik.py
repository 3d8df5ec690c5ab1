"""Whole-body leg inverse kinematics of NAO: soles and centre of mass on their references.

Unknowns (15): the torso position in world, its yaw (roll and pitch are held at given values)
and the 11 leg DOF (one HipYawPitch for both hips: the yaw difference of the feet is shared
between it and the torso yaw). Tasks (15): the pose of each sole (flat at a yaw, or any
rotation) and the CoM position in world. The residuals are the sole twists
log6(oMsole^-1 oMtarget) in the sole frames and the CoM error in world; the square system is
solved by Gauss-Newton on the Pinocchio frame Jacobians (LOCAL) and CoM Jacobian, damped
(Levenberg-Marquardt, damping growing with the squared residual) away from the solution or near
a singularity. Each cycle is warm-started from the previous solutions (linear extrapolation of
the last two), which takes one step in most cycles of a walk.

Every step is bounded and projected on the joint limits: the joints a step takes across a limit
are frozen on it and the step re-solved for the others. An unreachable target (``reachable``
false, with the reason) is clamped: the result is the farthest reachable configuration on the
way from the warm start toward the target, found by bisection, so the angles are always within
limits and consistent (both soles and the CoM move together). Only malformed inputs (NaN, wrong
shapes) raise KinematicsError.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _dgesv
from scipy.linalg.lapack import dposv as _dposv

from ...core.errors import KinematicsError
from ...core.footsteps import wrap_angle
from .joints import LEG_DOF_NAMES, LEG_JOINT_NAMES, LEG_JOINT_TO_DOF, finite_number
from .model import NUM_LEG_DOF, NaoModel, load_nao_model

#: height [m] added to the LIP CoM height (params com_height_m, 0.245 m for NAO) to get the CoM
#: target of the whole-body model. At 0.245 m NAO is in a deep crouch (knees at 96 deg) and the
#: swing hip pitch reaches its -88 deg limit when the swing foot is ahead; at 0.265 m every leg
#: joint stays 0.25 rad or more inside its limits over the IS-MPC walk (knees at about 72 deg).
DEFAULT_COM_HEIGHT_OFFSET_M = 0.02

_NUM_UNKNOWNS = 4 + NUM_LEG_DOF
_LEG = slice(4, _NUM_UNKNOWNS)

#: (joint name, DOF index) of the 12 leg joints
_JOINT_DOF = tuple(zip(LEG_JOINT_NAMES, LEG_JOINT_TO_DOF))
#: residual (largest component, in convergence tolerances) under which plain Gauss-Newton steps
#: are tried
_GAUSS_NEWTON_TOLERANCES = 1000.0

#: the solve stops when a step without joints on a limit leaves 99 % of the residual
_STAGNATION = 0.99

#: Gauss-Newton steps at most of each bisection of the clamped best effort
_CLAMP_ITERATIONS = 6

#: HipYawPitch [rad] per rad of yaw difference of the feet (left minus right): its axes at 45
#: deg turn the legs apart by about sqrt(2) rad of yaw per rad (0.73 measured by the IK about
#: the bent-knee posture, up to 0.7 rad of difference)
_HIP_YAW_PITCH_PER_YAW = -0.73

#: nominal bent-knee leg posture (hip pitch, knee, ankle pitch) used for cold starts [rad]
_SEED_BEND = (-0.5, 1.0, -0.5)


@dataclass(frozen=True)
class IkSettings:
    """Tolerances, damping and step bounds of the leg IK.

    Attributes:
        max_iterations: Gauss-Newton steps per solve at most.
        tolerance_m: convergence tolerance on every sole and CoM position error [m].
        tolerance_rad: convergence tolerance on every sole orientation error [rad].
        sole_position_accept_m: a result farther than this from a sole target is unreachable.
        sole_orientation_accept_rad: same for the sole orientations [rad].
        com_accept_m: same for the CoM [m].
        damping: constant part of the damping (added to half the squared residual).
        max_step_m: bound on the torso displacement of one step [m].
        max_step_rad: bound on the change of any angle in one step [rad].
        stall_ratio: with a joint held on a limit, the solve stops when a step leaves the
            largest residual component above this fraction of the previous one (without, when
            it leaves it above 99 %).
        clamp_bisections: bisections of the clamped best effort for an unreachable target
            (0: return the least-squares compromise of the failed solve instead).

    """

    max_iterations: int = 20
    tolerance_m: float = 1e-5
    tolerance_rad: float = 1e-4
    sole_position_accept_m: float = 1e-3
    sole_orientation_accept_rad: float = 5e-3
    com_accept_m: float = 2e-3
    damping: float = 1e-8
    max_step_m: float = 0.05
    max_step_rad: float = 0.3
    stall_ratio: float = 0.9
    clamp_bisections: int = 5

    def __post_init__(self) -> None:
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise KinematicsError(
                f"{self.max_iterations!r} must be an integer >= 1", "max_iterations"
            )
        if not (isinstance(self.clamp_bisections, int) and self.clamp_bisections >= 0):
            raise KinematicsError(
                f"{self.clamp_bisections!r} must be an integer >= 0", "clamp_bisections"
            )
        for name in (
            "tolerance_m",
            "tolerance_rad",
            "sole_position_accept_m",
            "sole_orientation_accept_rad",
            "com_accept_m",
            "max_step_m",
            "max_step_rad",
            "stall_ratio",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise KinematicsError(f"{value!r} must be a positive number", name)
        if not (math.isfinite(self.damping) and self.damping >= 0.0):
            raise KinematicsError(f"{self.damping!r} must be >= 0", "damping")


@dataclass(frozen=True)
class IkResult:
    """One IK solution: the angles to command and how well they meet the references.

    Attributes:
        joint_angles: the 12 leg joint angles by Aldebaran name [rad] (both HipYawPitch).
        leg_q: the 11 leg DOF in ismpc_ros.robots.nao.joints.LEG_DOF_NAMES order [rad].
        base: the torso pose in world that goes with them.
        base_yaw_rad: the torso yaw [rad].
        sole_position_error_m: largest distance of a sole from its target [m] (FK of leg_q).
        sole_orientation_error_rad: largest rotation angle of a sole from its target [rad].
        com_error_m: distance of the CoM from its target [m].
        converged: every error is below the convergence tolerances.
        reachable: every error is below the acceptance tolerances (1 mm soles, 2 mm CoM).
        reason: why the target is unreachable ("" when reachable).
        iterations: Gauss-Newton steps taken.
        stalled: the solve stopped because a step no longer reduced the residual enough.
        clamped: the limits that bound the solve: leg DOF -> "lower" or "upper", for the DOF
            the projection held on a limit (for an unreachable target, those met just beyond
            the clamped best effort, which stops short of them).
        unknowns: the solver's unknowns: torso position, torso yaw, 11 leg DOF (shape (15,)),
            a warm start for the next solve.
        solve_time_s: wall time of the solve [s].
        sole_yaws_rad: the yaws about the world z axis of l_sole and r_sole that the forward
            kinematics of leg_q and base reaches [rad], in (-pi, pi] (atan2 of the sole's
            x axis): against the targets' yaws, the yaw NAO's shared HipYawPitch leaves.

    """

    joint_angles: dict[str, float]
    leg_q: np.ndarray
    base: pin.SE3
    base_yaw_rad: float
    sole_position_error_m: float
    sole_orientation_error_rad: float
    com_error_m: float
    converged: bool
    reachable: bool
    reason: str
    iterations: int
    stalled: bool = False
    clamped: dict[str, str] = field(default_factory=dict)
    unknowns: np.ndarray = field(default_factory=lambda: np.zeros(_NUM_UNKNOWNS))
    solve_time_s: float = 0.0
    sole_yaws_rad: tuple[float, float] = (0.0, 0.0)


def _numbers(value: object, count: int, name: str, what: str) -> list[float]:
    """``count`` finite floats from a sequence, or KinematicsError naming the input."""
    try:
        values = [float(v) for v in value]  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise KinematicsError(f"must be {what}", name) from None
    if len(values) != count:
        raise KinematicsError(f"must be {what}, got {len(values)} numbers", name)
    if not all(map(math.isfinite, values)):
        raise KinematicsError(f"must be finite, got {values}", name)
    return values


def _target_pose(value: object, name: str) -> pin.SE3:
    """A sole target: an SE3, or (x, y, z, yaw) for a flat sole."""
    if isinstance(value, pin.SE3):
        if not (np.all(np.isfinite(value.translation)) and np.all(np.isfinite(value.rotation))):
            raise KinematicsError("sole pose must be finite", name)
        return pin.SE3(value)
    x, y, z, yaw = _numbers(value, 4, name, "(x, y, z, yaw) or a pinocchio.SE3")
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z]))


class NaoLegIk:
    """Leg IK of one NAO model, warm-started from its previous reachable solution.

    Not thread-safe (it reuses the model's Pinocchio data and its own buffers).
    """

    def __init__(self, model: NaoModel | None = None, settings: IkSettings | None = None) -> None:
        self.model = model if model is not None else load_nao_model()
        self.settings = settings if settings is not None else IkSettings()
        s = self.settings
        self._inverse_tolerance = 1.0 / np.array(
            ([s.tolerance_m] * 3 + [s.tolerance_rad] * 3) * 2 + [s.tolerance_m] * 3
        )
        self._lower = self.model.lower.copy()
        self._upper = self.model.upper.copy()
        # model velocity from (torso velocity in world, torso yaw rate, leg DOF rates)
        self._map = self.model.velocity_map(4)
        seed = np.zeros(NUM_LEG_DOF)
        for side in (1, 6):  # hip pitch, knee, ankle pitch of each leg
            seed[side + 1 : side + 4] = _SEED_BEND
        self._seed_leg = np.clip(seed, self._lower, self._upper)
        kinematics = self.model.forward(self._seed_leg)
        self._seed_com = kinematics.com
        self._seed_sole_z = 0.5 * (
            kinematics.left_sole.translation[2] + kinematics.right_sole.translation[2]
        )
        self._last: np.ndarray | None = None
        self._before_last: np.ndarray | None = None
        self._residual = np.zeros(15)
        self._scratch = np.zeros(15)
        self._leg_buffer = np.zeros(NUM_LEG_DOF)
        self._level_key: tuple[float, float] | None = None
        self._level: list[float] = [0.0, 0.0, 0.0, 1.0]

    def reset(self) -> None:
        """Forget the warm start: the next solve starts from the nominal posture."""
        self._last = None
        self._before_last = None

    def seed(self, com: np.ndarray, left: pin.SE3, right: pin.SE3) -> np.ndarray:
        """Cold-start unknowns: bent knees, torso yaw between the feet, CoM over its target.

        HipYawPitch starts where the feet's yaw difference puts it to first order (without,
        a cold solve of feet toed in by 0.9 rad stalled short of them).
        """
        yaw = math.atan2(
            left.rotation[1, 0] + right.rotation[1, 0], left.rotation[0, 0] + right.rotation[0, 0]
        )
        c, s = math.cos(yaw), math.sin(yaw)
        offset = self._seed_com
        x = np.empty(_NUM_UNKNOWNS)
        x[0] = com[0] - (c * offset[0] - s * offset[1])
        x[1] = com[1] - (s * offset[0] + c * offset[1])
        x[2] = 0.5 * (left.translation[2] + right.translation[2]) - self._seed_sole_z
        x[3] = yaw
        x[_LEG] = self._seed_leg
        difference = wrap_angle(_yaw_of(left.rotation) - _yaw_of(right.rotation))
        if difference != 0.0:  # the feet's yaw difference goes through the shared joint
            x[4] = min(max(_HIP_YAW_PITCH_PER_YAW * difference, self._lower[0]), self._upper[0])
        return x

    def solve(
        self,
        com_in_world: object,
        left_sole: object,
        right_sole: object,
        torso_roll_rad: float = 0.0,
        torso_pitch_rad: float = 0.0,
        initial: IkResult | np.ndarray | None = None,
    ) -> IkResult:
        """Joint angles putting the soles on their targets and the CoM on its target.

        Args:
            com_in_world: CoM target (x, y, z) [m].
            left_sole: l_sole target: (x, y, z, yaw) of a flat sole, or a pinocchio.SE3.
            right_sole: r_sole target, same form.
            torso_roll_rad: torso roll held [rad].
            torso_pitch_rad: torso pitch held [rad].
            initial: warm start (a previous result or its ``unknowns``); default: the last
                reachable solution of this solver (an unreachable target does not replace it),
                extrapolated from the one before when the two are consecutive, else the
                nominal bent-knee posture.

        Raises:
            KinematicsError: a non-finite or malformed input.

        """
        started = time.perf_counter()
        com = np.array(_numbers(com_in_world, 3, "com_in_world", "3 numbers (x, y, z)"))
        left = _target_pose(left_sole, "left_sole")
        right = _target_pose(right_sole, "right_sole")
        if initial is not None:
            x = self._initial_unknowns(initial)
        elif self._last is not None:
            x = self._predicted()
        else:
            x = self.seed(com, left, right)
        level = self._level_quaternion(torso_roll_rad, torso_pitch_rad)
        result = self._iterate(x, com, left, right, level, started, self.settings.max_iterations)
        if not result.reachable and self.settings.clamp_bisections > 0:
            result = self._clamp_target(x, com, left, right, level, started, result)
        if result.reachable:
            self._before_last = self._last if initial is None else None
            self._last = result.unknowns.copy()
        else:
            self._before_last = None
        return result

    def linearize(
        self,
        unknowns: np.ndarray,
        com_in_world: object,
        left_sole: object,
        right_sole: object,
        torso_roll_rad: float = 0.0,
        torso_pitch_rad: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The residual (15,) and the Jacobian (15, 15) the solver uses at ``unknowns``.

        Residual: twist log6(oMsole^-1 oMtarget) of each sole (linear then angular, sole
        frame), CoM target minus CoM (world). Jacobian J: the first-order change of the sole and
        CoM tasks, so that the residual changes by about -J dx when the unknowns (torso
        position, torso yaw, 11 leg DOF; the DOF clipped to their limits first) change by dx.
        For tests and diagnostics.
        """
        x = self._initial_unknowns(unknowns)
        com = np.array(_numbers(com_in_world, 3, "com_in_world", "3 numbers (x, y, z)"))
        level = self._level_quaternion(torso_roll_rad, torso_pitch_rad)
        self._place(
            x,
            com,
            _target_pose(left_sole, "left_sole"),
            _target_pose(right_sole, "right_sole"),
            level,
        )
        return self._residual.copy(), self._jacobian().copy()

    def _level_quaternion(self, torso_roll_rad: object, torso_pitch_rad: object) -> list[float]:
        """The torso orientation (x, y, z, w) held: roll and pitch, no yaw (cached)."""
        roll = finite_number(torso_roll_rad, "torso_roll_rad")
        pitch = finite_number(torso_pitch_rad, "torso_pitch_rad")
        if self._level_key != (roll, pitch):
            self._level_key = (roll, pitch)
            self._level = pin.Quaternion(pin.rpy.rpyToMatrix(roll, pitch, 0.0)).coeffs().tolist()
        return self._level

    def _predicted(self) -> np.ndarray:
        """Warm start: the last solution, extrapolated linearly from the one before it.

        The references of consecutive cycles move smoothly, so the extrapolation starts the
        solve much closer to the solution than the last solution alone (about one
        Gauss-Newton step fewer). Without two consecutive reachable solutions, the last one.
        """
        last = self._last
        assert last is not None
        if self._before_last is None:
            return last.copy()
        x = 2.0 * last - self._before_last
        x[_LEG] = x[_LEG].clip(self._lower, self._upper)
        return x

    def _initial_unknowns(self, initial: IkResult | np.ndarray) -> np.ndarray:
        x = initial.unknowns if isinstance(initial, IkResult) else np.asarray(initial, float)
        if x.shape != (_NUM_UNKNOWNS,) or not np.all(np.isfinite(x)):
            raise KinematicsError(f"warm start must be {_NUM_UNKNOWNS} finite numbers", "initial")
        x = x.copy()
        x[_LEG] = np.clip(x[_LEG], self._lower, self._upper)
        return x

    def _place(
        self, x: np.ndarray, com: np.ndarray, left: pin.SE3, right: pin.SE3, level: list[float]
    ) -> tuple[pin.SE3, pin.SE3]:
        """Sole placements of the unknowns x, and the residual in self._residual.

        Sole residuals are the twists log6(oMsole^-1 oMtarget) in the sole frames, the CoM one
        the target minus the CoM in world.
        """
        lx, ly, lz, lw = level
        half = 0.5 * x[3]
        c, s = math.cos(half), math.sin(half)
        quaternion = (c * lx - s * ly, c * ly + s * lx, c * lz + s * lw, c * lw - s * lz)
        oml, omr, com_now = self.model.place(x[_LEG], x[:3], quaternion)
        e = self._residual
        e[0:6] = pin.log6(oml.actInv(left)).vector
        e[6:12] = pin.log6(omr.actInv(right)).vector
        np.subtract(com, com_now, out=e[12:15])
        return oml, omr

    def _jacobian(self) -> np.ndarray:
        """(15, 15) Jacobian of the residual tasks at the last placement, over the unknowns."""
        rotation = self.model.base_rotation
        velocity_map = self._map
        velocity_map[0:3, 0:3] = rotation.T  # torso velocity: world -> torso frame
        velocity_map[3:6, 3] = rotation[2]  # yaw rate about world z, in the torso frame
        return self.model.frame_jacobians(pin.LOCAL) @ velocity_map

    def _clamp_target(
        self,
        x0: np.ndarray,
        com: np.ndarray,
        left: pin.SE3,
        right: pin.SE3,
        level: list[float],
        started: float,
        failed: IkResult,
    ) -> IkResult:
        """Best effort for an unreachable target: the farthest reachable point on the way.

        The targets are moved along the straight line (screw motion for the soles) from the
        soles and CoM of the warm start x0 toward the requested ones; the largest fraction of
        the way still reachable is found by bisection. The result reports its errors with
        respect to the requested targets, ``reachable`` false, and as ``clamped`` the limits
        met by the unreachable attempt nearest the boundary.
        """
        s = self.settings
        left0, right0 = (
            pin.SE3(placement) for placement in self._place(x0, com, left, right, level)
        )
        com0 = com - self._residual[12:15]
        best_x, best_alpha, low, high = x0, 0.0, 0.0, 1.0
        nearest_failure = failed  # the unreachable attempt nearest the reachable boundary
        iterations = failed.iterations
        for _ in range(s.clamp_bisections):
            alpha = 0.5 * (low + high)
            attempt = self._iterate(
                best_x,
                com0 + alpha * (com - com0),
                pin.SE3.Interpolate(left0, left, alpha),
                pin.SE3.Interpolate(right0, right, alpha),
                level,
                started,
                min(s.max_iterations, _CLAMP_ITERATIONS),
            )
            iterations += attempt.iterations
            if attempt.reachable:
                best_x, best_alpha, low = attempt.unknowns, alpha, alpha
            else:
                high, nearest_failure = alpha, attempt
        result = self._iterate(best_x, com, left, right, level, started, 0)
        held = {**nearest_failure.clamped, **result.clamped}
        reason = result.reason + f"; clamped to {best_alpha:.0%} of the way from the warm start"
        if held:
            reason += "; limits reached: " + ", ".join(
                f"{name} ({bound})" for name, bound in held.items()
            )
        return replace(
            result,
            reason=reason,
            clamped=held,
            iterations=iterations,
            stalled=failed.stalled,
            solve_time_s=time.perf_counter() - started,
        )

    def _iterate(
        self,
        x: np.ndarray,
        com: np.ndarray,
        left: pin.SE3,
        right: pin.SE3,
        level: list[float],
        started: float,
        max_iterations: int,
    ) -> IkResult:
        s = self.settings
        e, scratch = self._residual, self._scratch
        clamped = np.zeros(NUM_LEG_DOF, dtype=bool)
        iterations = 0
        previous = math.inf
        stalled = False
        while True:
            oml, omr = self._place(x, com, left, right, level)
            np.multiply(e, self._inverse_tolerance, out=scratch)
            size = float(np.abs(scratch, out=scratch).max())  # largest error in tolerances
            converged = size <= 1.0
            if converged or iterations >= max_iterations:
                break
            if size > (s.stall_ratio if clamped.any() else _STAGNATION) * previous:
                stalled = True  # no progress: a joint limit or an unreachable target
                break
            previous = size
            x = self._step(x, self._jacobian(), e, clamped, size)
            iterations += 1
        position_error = max(
            math.hypot(*left.actInv(oml).translation), math.hypot(*right.actInv(omr).translation)
        )
        orientation_error = max(math.hypot(*e[3:6]), math.hypot(*e[9:12]))
        com_error = math.hypot(*e[12:15])
        reachable = (
            position_error <= s.sole_position_accept_m
            and orientation_error <= s.sole_orientation_accept_rad
            and com_error <= s.com_accept_m
        )
        leg_q = x[_LEG].copy()
        at_limit = self._limits_held(leg_q, clamped) if clamped.any() else {}
        reason = (
            ""
            if reachable
            else _unreachable_reason(left, right, oml, omr, orientation_error, com_error, at_limit)
        )
        values = leg_q.tolist()
        return IkResult(
            joint_angles={name: values[dof] for name, dof in _JOINT_DOF},
            leg_q=leg_q,
            base=pin.SE3(self.model.data.oMi[1]),
            base_yaw_rad=float(x[3]),
            sole_position_error_m=position_error,
            sole_orientation_error_rad=orientation_error,
            com_error_m=com_error,
            converged=converged,
            reachable=reachable,
            reason=reason,
            iterations=iterations,
            stalled=stalled,
            clamped=at_limit,
            unknowns=x,
            solve_time_s=time.perf_counter() - started,
            sole_yaws_rad=(_yaw_of(oml.rotation), _yaw_of(omr.rotation)),
        )

    def _step(
        self,
        x: np.ndarray,
        jacobian: np.ndarray,
        residual: np.ndarray,
        clamped: np.ndarray,
        size: float,
    ) -> np.ndarray:
        """One Gauss-Newton step, bounded, projected on the joint limits.

        Near the solution (every residual component within 1000 tolerances: 1 cm and 0.1 rad
        by default; ``size`` is the largest in tolerances) and away from singularities the
        plain Gauss-Newton step of the square system is taken; otherwise the step is damped by
        ``damping`` plus half the squared residual (Levenberg-Marquardt).
        """
        s = self.settings
        step = None
        if size < _GAUSS_NEWTON_TOLERANCES:
            _, _, solution, info = _dgesv(jacobian, residual)
            if info == 0 and np.abs(solution, out=self._scratch).max() < s.max_step_m:
                step = solution
        if step is None:
            step = self._damped_step(
                jacobian, residual, np.ones(_NUM_UNKNOWNS, dtype=bool), np.zeros(_NUM_UNKNOWNS)
            )
        target = x[_LEG] + step[_LEG]
        inside = np.clip(target, self._lower, self._upper, out=self._leg_buffer)
        if np.not_equal(inside, target).any():
            step = self._projected_step(x, jacobian, residual, step, clamped)
            x = x + step
            x[_LEG] = x[_LEG].clip(self._lower, self._upper)
            return x
        return x + step

    def _damped_step(
        self, jacobian: np.ndarray, residual: np.ndarray, free: np.ndarray, step: np.ndarray
    ) -> np.ndarray:
        """Levenberg-Marquardt step of the free unknowns, the others moving by ``step``."""
        s = self.settings
        step = step.copy()
        if free.all():
            columns, rhs = jacobian, residual
        else:
            columns = jacobian[:, free]
            rhs = residual - jacobian[:, ~free] @ step[~free]
        hessian = columns.T @ columns
        hessian.flat[:: hessian.shape[0] + 1] += s.damping + 0.5 * float(rhs @ rhs)
        _, solution, info = _dposv(hessian, columns.T @ rhs)
        if info != 0:  # not positive definite: only with damping 0 on a singular Jacobian
            solution = np.linalg.lstsq(hessian, columns.T @ rhs, rcond=None)[0]
        step[free] = solution
        _bound_step(step, s.max_step_m, s.max_step_rad)
        return step

    def _projected_step(
        self,
        x: np.ndarray,
        jacobian: np.ndarray,
        residual: np.ndarray,
        step: np.ndarray,
        clamped: np.ndarray,
    ) -> np.ndarray:
        """Freeze the joints a step takes across a limit on it; re-solve for the others."""
        free = np.ones(_NUM_UNKNOWNS, dtype=bool)
        leg = x[_LEG]
        for _ in range(4):
            target = leg + step[_LEG]
            crossing = ((target < self._lower) | (target > self._upper)) & free[_LEG]
            if not crossing.any():
                break
            clamped |= crossing
            free[_LEG] &= ~crossing
            step[_LEG] = np.clip(target, self._lower, self._upper) - leg
            step = self._damped_step(jacobian, residual, free, step)
        return step

    def _limits_held(self, leg_q: np.ndarray, clamped: np.ndarray) -> dict[str, str]:
        held: dict[str, str] = {}
        for i in np.flatnonzero(clamped):
            if leg_q[i] <= self._lower[i]:
                held[LEG_DOF_NAMES[i]] = "lower"
            elif leg_q[i] >= self._upper[i]:
                held[LEG_DOF_NAMES[i]] = "upper"
        return held


def _yaw_of(rotation: np.ndarray) -> float:
    """The yaw of a rotation's x axis about the world z axis [rad]."""
    return math.atan2(float(rotation[1, 0]), float(rotation[0, 0]))


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def _bound_step(step: np.ndarray, max_m: float, max_rad: float) -> None:
    """Scale the step in place so that it moves the torso and every angle boundedly."""
    scale = 1.0
    moved = _norm(step[:3])
    if moved > max_m:
        scale = max_m / moved
    turned = float(np.max(np.abs(step[3:])))
    if turned * scale > max_rad:
        scale = max_rad / turned
    if scale < 1.0:
        step *= scale


def _unreachable_reason(
    left: pin.SE3,
    right: pin.SE3,
    oml: pin.SE3,
    omr: pin.SE3,
    orientation_error: float,
    com_error: float,
    at_limit: dict[str, str],
) -> str:
    parts = [
        f"left sole {math.dist(left.translation, oml.translation) * 1e3:.1f} mm and "
        f"right sole {math.dist(right.translation, omr.translation) * 1e3:.1f} mm from "
        "their targets",
        f"sole orientation {math.degrees(orientation_error):.2f} deg off",
        f"CoM {com_error * 1e3:.1f} mm off",
    ]
    if at_limit:
        parts.append(
            "joints on a limit: "
            + ", ".join(f"{name} ({bound})" for name, bound in at_limit.items())
        )
    return "target unreachable: " + "; ".join(parts)
