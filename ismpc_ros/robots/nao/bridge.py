"""From gait references (CoM and soles at t_k and t_{k+1}) to NAO joint commands.

The gait generator publishes, each control period delta, the CoM and both soles at t_k and at
t_{k+1} with their velocities. NAO's motors take joint angles every 12 ms (LoLA's cycle). The
bridge samples the references on the command grid t = n / rate (cubic Hermite interpolation
between the two samples of the reference that covers t: positions and velocities match at both
ends, so a cubic swing profile is reproduced exactly), solves the leg IK there (warm-started
from the previous command), enforces the joint position and velocity limits, and hands out the
commands whose time has come. It also runs the stiffness ramp of the motors: up over about a
second when the walk starts, down when it stops or the robot falls.

Pure numpy and Pinocchio: ``nodes/nao_bridge_node.py`` is the thin ROS side.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...core.errors import KinematicsError
from ...core.footsteps import wrap_angle
from .ik import DEFAULT_COM_HEIGHT_OFFSET_M, IkResult, NaoLegIk
from .joints import (
    DEFAULT_UPPER_BODY_POSTURE,
    enforce_limits,
    joint_state_angles,
)

#: LoLA's cycle: NAO's motor boards take a command every 12 ms (83.3 Hz)
DEFAULT_COMMAND_RATE_HZ = 83.0
#: the longest gait period a reference may have (the config's sampling_time_s is at most 1 s):
#: the instants a reference covers, and so the commands one call solves, stay bounded
MAX_GAIT_PERIOD_NS = 1_000_000_000


@dataclass(frozen=True)
class BridgeSettings:
    """What the bridge needs besides the model.

    Attributes:
        command_rate_hz: joint commands per second (the command grid is t = n / rate).
        com_height_offset_m: added to the reference CoM height for the whole-body model (the
            LIP's z_c = 0.245 m puts NAO in too deep a crouch; see nao_ik).
        stiffness: motor stiffness once ramped up, in [0, 1].
        stiffness_ramp_s: time to ramp the stiffness from 0 to `stiffness` (and back) [s].
        stale_after_periods: commands wait for a reference that covers their time; when none
            has come for this many gait periods, both of the clock and of wall time (a clock
            running faster than real time must not outrun a bridge that is merely behind), the
            last command is held and the bridge reports it.
        continuous_reference: the CoM reference of [t_k, t_{k+1}] starts where the previous
            one ended (its CoM position and velocity at t_{k+1}, and its sole velocities;
            the sole positions stay the new reference's, a landing may snap a foot onto its
            footstep) instead of at the new state estimate: a feedback correction at t_k
            then bends the CoM path over the tick instead of making it jump (off: every
            reference is sampled as it came).
        com_correction_gain: an integral correction of the CoM target, per reference, of
            this fraction of the gap between the previous reference's CoM at t_k (the
            controller's LIP prediction) and the new reference's CoM at t_k (the state
            estimate): with a LIP observer of position gain l in the state, that gap is
            l (prediction - measurement), so gain g takes g l of the measured lag per tick.
            It removes a position-servoed body's steady sag and lag, which the feedback
            would otherwise meet as a drift every tick. The correction is ramped over the
            tick (its value of t_k at t_k, the new one at t_{k+1}). 0: off (the default: on
            a real robot only once its measured lag says so).
        catch_up_periods: an instant that has no reference, and will get none (a later
            reference has come, or none came for stale_after_periods), is held one instant
            at a time only within this many gait periods of now: further behind, the bridge
            jumps to the latest due instant and counts the instants jumped over
            (stats.jumped_instants). One call's work stays bounded whatever the clock does
            (a wall clock read against references stamped on sim time is 1e17 instants
            ahead of them).
        extrapolate_s: an instant past the latest reference's t_{k+1}, by at most this long
            [s], is commanded at once from that reference (stats.extrapolated) instead of
            waiting for its own: along its preview, the controller's plan for the instants
            after t_{k+1}, where it has one, and past that carried on at its last velocity
            (positions continuous, velocities too). On the wall clock the reference of t_k
            comes some milliseconds after t_k, and on a loaded PC now and then a few periods
            late: the body must not wait, nor freeze, that long. 0 (the default, lock-step):
            an instant waits for the reference that covers it.

    """

    command_rate_hz: float = DEFAULT_COMMAND_RATE_HZ
    com_height_offset_m: float = DEFAULT_COM_HEIGHT_OFFSET_M
    stiffness: float = 1.0
    stiffness_ramp_s: float = 1.0
    stale_after_periods: float = 4.0
    continuous_reference: bool = False
    com_correction_gain: float = 0.0
    catch_up_periods: float = 8.0
    extrapolate_s: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("command_rate_hz", self.command_rate_hz, 1.0, 1000.0),
            ("com_height_offset_m", self.com_height_offset_m, -0.1, 0.1),
            ("stiffness", self.stiffness, 0.0, 1.0),
            ("stiffness_ramp_s", self.stiffness_ramp_s, 0.0, 60.0),
            ("stale_after_periods", self.stale_after_periods, 0.5, 1000.0),
            ("com_correction_gain", self.com_correction_gain, 0.0, 10.0),
            ("catch_up_periods", self.catch_up_periods, 1.0, 1000.0),
            ("extrapolate_s", self.extrapolate_s, 0.0, 1.0),
        )
        for name, value, low, high in checks:
            if not (
                isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high
            ):
                raise KinematicsError(f"{value!r} must be a number in [{low:g}, {high:g}]", name)

    @property
    def command_period_ns(self) -> int:
        """Time between two commands [ns]."""
        return int(round(1e9 / self.command_rate_hz))


@dataclass(frozen=True)
class GaitReference:
    """One gait reference: CoM and soles at t_k (row 0), t_{k+1} (row 1), world frame.

    Positions and velocities are (n, 3) arrays [m], [m/s], n >= 2; t_ns is t_k, delta_ns
    t_{k+1} - t_k. Rows 2 .. n - 1 are the preview (core/reference_preview.py): what the
    controller plans at t_{k+2} .., one period apart, used only past t_{k+1}.

    sole_yaws_rad: (n, 2) the yaw about the world z axis of l_sole (column 0) and r_sole
    (column 1) at each row [rad], unwrapped along the rows (consecutive rows differ by less
    than pi); None: both soles at yaw 0, a straight walk (every command as before yaws
    existed). sole_yaw_rates_radps: (n, 2) their rates [rad/s] (gait_reference derives them
    when not given); None: the yaw goes linearly from row to row (held past the last one).
    """

    t_ns: int
    delta_ns: int
    com: np.ndarray
    com_velocity: np.ndarray
    left_sole: np.ndarray
    left_sole_velocity: np.ndarray
    right_sole: np.ndarray
    right_sole_velocity: np.ndarray
    sole_yaws_rad: np.ndarray | None = None
    sole_yaw_rates_radps: np.ndarray | None = None

    @property
    def end_ns(self) -> int:
        """t_{k+1} [ns]."""
        return self.t_ns + self.delta_ns

    def covers(self, t_ns: int) -> bool:
        """True when t_k <= t < t_{k+1}: each instant has one reference, t_{k+1} the next."""
        return self.t_ns <= t_ns < self.end_ns

    @property
    def preview_end_ns(self) -> int:
        """The last instant the reference plans (t_{k+1} without a preview) [ns]."""
        return self.t_ns + (self.com.shape[0] - 1) * self.delta_ns

    def _segment(self, t_ns: int) -> tuple[int, float]:
        """The row i whose segment [row i, row i + 1] holds t, and t's fraction of it."""
        last = self.com.shape[0] - 1
        i = min(max((t_ns - self.t_ns) // self.delta_ns, 0), last - 1) if t_ns > self.end_ns else 0
        start_ns = self.t_ns + i * self.delta_ns
        return i, min(max((t_ns - start_ns) / self.delta_ns, 0.0), 1.0)

    def sample(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM, left sole and right sole positions (3,) at t (cubic Hermite, clamped).

        Between two rows the Hermite cubic of their positions and velocities (t_k to t_{k+1}
        first, then along the preview); past the last row (an extrapolation,
        BridgeSettings.extrapolate_s) each goes on from it at its velocity.
        """
        last = self.com.shape[0] - 1
        if t_ns > self.preview_end_ns:
            lead = (t_ns - self.preview_end_ns) * 1e-9
            return (
                self.com[last] + lead * self.com_velocity[last],
                self.left_sole[last] + lead * self.left_sole_velocity[last],
                self.right_sole[last] + lead * self.right_sole_velocity[last],
            )
        i, s = self._segment(t_ns)
        duration = self.delta_ns * 1e-9
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = (s**3 - 2 * s**2 + s) * duration
        h01 = -2 * s**3 + 3 * s**2
        h11 = (s**3 - s**2) * duration

        def at(p: np.ndarray, v: np.ndarray) -> np.ndarray:
            return h00 * p[i] + h10 * v[i] + h01 * p[i + 1] + h11 * v[i + 1]

        return (
            at(self.com, self.com_velocity),
            at(self.left_sole, self.left_sole_velocity),
            at(self.right_sole, self.right_sole_velocity),
        )

    def sample_yaws(self, t_ns: int) -> tuple[float, float]:
        """The yaws of l_sole and r_sole at t [rad] ((0, 0) when the reference has none).

        With rates, the Hermite cubic of each yaw and its rate between two rows (like the
        positions); without, linear between the rows. Past the last row: on at the last rate
        (held without rates).
        """
        yaws = self.sole_yaws_rad
        if yaws is None:
            return 0.0, 0.0
        rates = self.sole_yaw_rates_radps
        last = yaws.shape[0] - 1
        if t_ns > self.preview_end_ns:
            if rates is None:
                return float(yaws[last, 0]), float(yaws[last, 1])
            lead = (t_ns - self.preview_end_ns) * 1e-9
            extrapolated = yaws[last] + lead * rates[last]
            return float(extrapolated[0]), float(extrapolated[1])
        i, s = self._segment(t_ns)
        if rates is None:
            value = (1.0 - s) * yaws[i] + s * yaws[i + 1]
        else:
            duration = self.delta_ns * 1e-9
            value = (
                (2 * s**3 - 3 * s**2 + 1) * yaws[i]
                + (s**3 - 2 * s**2 + s) * duration * rates[i]
                + (-2 * s**3 + 3 * s**2) * yaws[i + 1]
                + (s**3 - s**2) * duration * rates[i + 1]
            )
        return float(value[0]), float(value[1])


def _yaw_table(value: Any, rows: int, name: str) -> np.ndarray | None:
    """An (rows, 2) finite table of the soles' yaws or yaw rates, or None."""
    if value is None:
        return None
    try:
        table = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise KinematicsError(f"must be ({rows}, 2) numbers (left, right per row)", name) from None
    if table.shape != (rows, 2):
        raise KinematicsError(
            f"must be ({rows}, 2): (left, right) per row, now, next and preview; "
            f"got shape {table.shape}",
            name,
        )
    if not np.isfinite(table).all():
        raise KinematicsError("is not finite", name)
    return table


def monotone_rates(values: np.ndarray, delta_s: float) -> np.ndarray | None:
    """Rates for a Hermite cubic through rows one period apart that never overshoots them.

    values: (n, m), one row per period. At an interior row the harmonic mean of the chords on
    either side when they have the same sign, 0 when not (a turn of direction, or a foot
    that has stopped: a landed sole's yaw stays put); at the first and the last row the
    chord to its neighbour (Fritsch and Butland's monotone cubic). None for fewer than three
    rows: the chord alone gives linear interpolation.
    """
    if values.shape[0] < 3:
        return None
    chords = np.diff(values, axis=0) / delta_s
    before, after = chords[:-1], chords[1:]
    same_sign = before * after > 0.0
    product = np.where(same_sign, before * after, 0.0)
    total = np.where(same_sign, before + after, 1.0)
    rates = np.empty_like(values)
    rates[0], rates[-1] = chords[0], chords[-1]
    rates[1:-1] = 2.0 * product / total
    return rates


def gait_reference(
    t_ns: int,
    delta_ns: int,
    positions_now: np.ndarray,
    velocities_now: np.ndarray,
    positions_next: np.ndarray,
    velocities_next: np.ndarray,
    preview: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    sole_yaws_rad: Any = None,
    sole_yaw_rates_radps: Any = None,
) -> GaitReference:
    """A GaitReference from the (4, 3) tables of joints com, zmp, l_sole, r_sole.

    preview: the (positions, velocities) tables of t_{k+2}, t_{k+3}, .. (none: the reference
    ends at t_{k+1}).
    sole_yaws_rad: the soles' yaws about the world z axis [rad], one (left, right) pair per
    row: t_k, t_{k+1}, then one per preview table (shape (2 + len(preview), 2)); None: yaw 0
    (a straight walk, the commands bit-identical to those of a reference without yaws). Any
    angles: each row is unwrapped onto the one before (rows of a walk differ by far less than
    pi), so yaws wrapped to (-pi, pi] and accumulated ones give the same reference.
    sole_yaw_rates_radps: their rates [rad/s], same shape; None: derived from the rows
    (monotone_rates: smooth, no overshoot; linear for a reference of two rows). A yaw table
    of zeros without rates is no yaw table: the reference of a straight walk.

    Raises:
        KinematicsError: a non-finite value, a yaw table of the wrong shape, or a period not
            in (0, MAX_GAIT_PERIOD_NS].

    """
    pairs = [(positions_now, velocities_now), (positions_next, velocities_next), *preview]
    positions = np.array([np.asarray(p, dtype=float).reshape(4, 3) for p, _ in pairs])
    velocities = np.array([np.asarray(v, dtype=float).reshape(4, 3) for _, v in pairs])
    if not (np.isfinite(positions).all() and np.isfinite(velocities).all()):
        raise KinematicsError("the gait reference is not finite", "reference")
    if not 0 < delta_ns <= MAX_GAIT_PERIOD_NS:
        raise KinematicsError(
            f"period {delta_ns} ns must be positive and at most {MAX_GAIT_PERIOD_NS} ns",
            "reference",
        )
    yaws = _yaw_table(sole_yaws_rad, len(pairs), "sole_yaws_rad")
    rates = _yaw_table(sole_yaw_rates_radps, len(pairs), "sole_yaw_rates_radps")
    if yaws is not None and not yaws.any() and (rates is None or not rates.any()):
        yaws = rates = None  # a straight walk's zeros: the reference without yaws
    if yaws is not None:
        yaws = np.unwrap(yaws, axis=0)
        if rates is None:
            rates = monotone_rates(yaws, delta_ns * 1e-9)
    return GaitReference(
        int(t_ns),
        int(delta_ns),
        positions[:, 0].copy(),
        velocities[:, 0].copy(),
        positions[:, 2].copy(),
        velocities[:, 2].copy(),
        positions[:, 3].copy(),
        velocities[:, 3].copy(),
        yaws,
        rates,
    )


def gait_reference_of(sample: Any) -> GaitReference:
    """The GaitReference of a decoded reference message (msg_adapters' ReferenceSample).

    The soles' yaws, when the sample has them: ``sample.sole_yaws_rad``, (left, right) per
    point (t_k, t_{k+1}, then each preview point), and optionally
    ``sample.sole_yaw_rates_radps`` alike; absent or None: yaw 0.

    Raises:
        KinematicsError: a non-finite value, a yaw table of the wrong shape, or a period not
            in (0, MAX_GAIT_PERIOD_NS].

    """
    preview = getattr(sample, "preview", ())
    return gait_reference(
        sample.t_ns,
        int(round(sample.delta_s * 1e9)),
        sample.positions_now,
        sample.velocities_now,
        sample.positions_next,
        sample.velocities_next,
        preview,
        getattr(sample, "sole_yaws_rad", None),
        getattr(sample, "sole_yaw_rates_radps", None),
    )


def reference_tables(
    com_height_m: float, ticks: list[dict[str, Any]]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The (4, 3) position and velocity tables (com, zmp, l_sole, r_sole) of closed-loop ticks.

    What the gait generator publishes for them: the CoM at com_height_m, the ZMP on the ground,
    the soles of feet_in_world; velocities by finite differences (zero at the first tick).
    """
    from ...core.simulation import feet_in_world

    positions = [
        np.array([[*tick["com"], com_height_m], [*tick["zmp"], 0.0], *feet_in_world(tick)])
        for tick in ticks
    ]
    if len(ticks) < 2:
        return positions, [np.zeros((4, 3)) for _ in positions]
    delta_s = ticks[1]["t"] - ticks[0]["t"]
    velocities = [np.zeros((4, 3))] + [
        (b - a) / delta_s for a, b in zip(positions[:-1], positions[1:])
    ]
    return positions, velocities


@dataclass(frozen=True)
class JointCommand:
    """One joint command on the command grid.

    Attributes:
        t_ns: its time [ns].
        positions: the 26 JointState names -> angle [rad] (limits enforced).
        velocities: name -> velocity [rad/s] (leg joints; 0 for the held upper body).
        targets: the CoM, left sole and right sole positions the IK was given [m].
        ik: the IK result (before the limits).
        bound: leg joint -> the limits that changed its IK angle.
        target_yaws: the yaws of l_sole and r_sole the IK was given [rad].

    """

    t_ns: int
    positions: dict[str, float]
    velocities: dict[str, float]
    targets: tuple[np.ndarray, np.ndarray, np.ndarray]
    ik: IkResult
    bound: dict[str, str]
    target_yaws: tuple[float, float] = (0.0, 0.0)


#: gait references kept for the commands still to send (256 x 50 ms = 12.8 s of NAO's gait): a
#: bridge that falls behind a walk running ahead of it (a lock-step LIP walk on a loaded
#: machine) still finds each instant's reference; instants older than the oldest kept
#: reference are skipped (stats.skipped_instants), never waited for
REFERENCES_KEPT = 256


@dataclass
class BridgeStats:
    """What the bridge did, for diagnostics and the README."""

    commands: int = 0
    unreachable: int = 0
    not_converged: int = 0
    limited_commands: int = 0
    limited_joints: dict[str, int] = field(default_factory=dict)
    stale_holds: int = 0
    extrapolated: int = 0
    skipped_instants: int = 0
    jumped_instants: int = 0
    ik_times_s: deque = field(default_factory=lambda: deque(maxlen=5000))
    max_sole_error_m: float = 0.0
    max_com_error_m: float = 0.0
    last_reason: str = ""
    #: per solved command: (t_ns, left and right sole yaw errors [rad]), the yaw the IK's
    #: forward kinematics reaches minus the target's (wrapped), whatever the IK's outcome
    sole_yaw_errors: deque = field(default_factory=lambda: deque(maxlen=20000))
    max_sole_yaw_error_rad: float = 0.0

    def sole_yaw_error_array(self) -> np.ndarray:
        """The kept sole yaw errors as an (n, 3) array: t_ns, left, right [rad]."""
        if not self.sole_yaw_errors:
            return np.zeros((0, 3))
        return np.array(self.sole_yaw_errors, dtype=float)

    def summary(self) -> dict[str, Any]:
        """Counts, IK residual maxima and the IK cost (median / p99 / max [ms])."""
        out: dict[str, Any] = {
            "commands": self.commands,
            "unreachable": self.unreachable,
            "not_converged": self.not_converged,
            "limited_commands": self.limited_commands,
            "stale_holds": self.stale_holds,
            "extrapolated_commands": self.extrapolated,
            "skipped_instants": self.skipped_instants,
            "jumped_instants": self.jumped_instants,
            "max_sole_error_mm": round(self.max_sole_error_m * 1e3, 4),
            "max_com_error_mm": round(self.max_com_error_m * 1e3, 4),
            "max_sole_yaw_error_deg": round(math.degrees(self.max_sole_yaw_error_rad), 5),
        }
        if self.limited_joints:
            out["limited_joints"] = ", ".join(
                f"{k} {v}" for k, v in sorted(self.limited_joints.items())
            )
        if self.last_reason:
            out["last_unreachable"] = self.last_reason
        if self.ik_times_s:
            ms = np.asarray(self.ik_times_s) * 1e3
            out.update(
                {
                    "ik_ms_median": round(float(np.median(ms)), 4),
                    "ik_ms_p99": round(float(np.percentile(ms, 99)), 4),
                    "ik_ms_max": round(float(ms.max()), 4),
                }
            )
        return out


class NaoBridge:
    """Gait references in, joint commands on the command grid out."""

    def __init__(
        self,
        settings: BridgeSettings | None = None,
        ik: NaoLegIk | None = None,
        upper_body: dict[str, float] | None = None,
    ) -> None:
        self.settings = settings or BridgeSettings()
        self.ik = ik or NaoLegIk()
        self.upper_body = dict(DEFAULT_UPPER_BODY_POSTURE if upper_body is None else upper_body)
        self.period_ns = self.settings.command_period_ns
        self._references: deque[GaitReference] = deque(maxlen=REFERENCES_KEPT)
        self._next_ns: int | None = None
        self._arrived_s = 0.0
        self._last: JointCommand | None = None
        self._last_ik: IkResult | None = None
        self.stats = BridgeStats()
        #: references as they came, and the CoM correction (start, end) of each, by t_k
        self._raw: dict[int, GaitReference] = {}
        self._corrections: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def com_correction(self) -> np.ndarray:
        """The CoM target correction (x, y) at the end of the latest reference [m]."""
        if not self._corrections:
            return np.zeros(2)
        return self._corrections[max(self._corrections)][1].copy()

    def _conditioned(self, reference: GaitReference) -> GaitReference:
        """The reference as sampled: continuous with the previous one, CoM target corrected."""
        s = self.settings
        if not s.continuous_reference and s.com_correction_gain == 0.0:
            return reference
        self._raw[reference.t_ns] = reference
        previous = self._raw.get(reference.t_ns - reference.delta_ns)
        for t in [t for t in self._raw if t < reference.t_ns - 4 * reference.delta_ns]:
            del self._raw[t]
            self._corrections.pop(t, None)
        com = reference.com.copy()
        com_velocity = reference.com_velocity.copy()
        left_velocity = reference.left_sole_velocity.copy()
        right_velocity = reference.right_sole_velocity.copy()
        yaw_rates = reference.sole_yaw_rates_radps
        start = end = np.zeros(2)
        if previous is not None:
            start = self._corrections.get(previous.t_ns, (start, start))[1]
            end = start + s.com_correction_gain * (previous.com[1, :2] - reference.com[0, :2])
            if s.continuous_reference:
                com[0] = previous.com[1]
                com_velocity[0] = previous.com_velocity[1]
                left_velocity[0] = previous.left_sole_velocity[1]
                right_velocity[0] = previous.right_sole_velocity[1]
                if yaw_rates is not None and previous.sole_yaw_rates_radps is not None:
                    yaw_rates = yaw_rates.copy()
                    yaw_rates[0] = previous.sole_yaw_rates_radps[1]
        self._corrections[reference.t_ns] = (start, end)
        com[0, :2] += start
        com[1:, :2] += end
        return GaitReference(
            reference.t_ns,
            reference.delta_ns,
            com,
            com_velocity,
            reference.left_sole,
            left_velocity,
            reference.right_sole,
            right_velocity,
            reference.sole_yaws_rad,
            yaw_rates,
        )

    @property
    def last_command(self) -> JointCommand | None:
        """The latest command handed out."""
        return self._last

    def add_reference(self, reference: GaitReference, wall_time_s: float | None = None) -> None:
        """A new gait reference (references of the same t_k replace each other).

        wall_time_s: when it arrived (time.monotonic() when not given).
        """
        self._arrived_s = time.monotonic() if wall_time_s is None else wall_time_s
        if self._references and reference.t_ns < self._references[-1].t_ns:
            return  # stale: the walk has moved on
        reference = self._conditioned(reference)
        if self._references and self._references[-1].t_ns == reference.t_ns:
            self._references.pop()
        self._references.append(reference)
        if self._next_ns is None:
            # the first command: the first grid instant at or after the first reference
            self._next_ns = -(-reference.t_ns // self.period_ns) * self.period_ns

    def hold_last(self, t_ns: int) -> JointCommand | None:
        """The last command again at t_ns, at rest (None before the first command)."""
        if self._last is None:
            return None
        self._last = JointCommand(
            t_ns,
            self._last.positions,
            {k: 0.0 for k in self._last.velocities},
            self._last.targets,
            self._last.ik,
            {},
            self._last.target_yaws,
        )
        return self._last

    def reference_at(self, t_ns: int) -> GaitReference | None:
        """The reference (as conditioned) that covers t_ns, among the latest few."""
        return self._covering(t_ns)

    @property
    def latest_reference_end_ns(self) -> int:
        """The end t_{k+1} of the latest reference (-1 before the first)."""
        return self._references[-1].end_ns if self._references else -1

    def _covering(self, t_ns: int) -> GaitReference | None:
        for reference in reversed(self._references):
            if reference.covers(t_ns):
                return reference
        return None

    def due_commands(self, now_ns: int, wall_time_s: float | None = None) -> list[JointCommand]:
        """The commands of every grid instant up to now whose reference has come, in order."""
        return list(self.iter_due_commands(now_ns, wall_time_s))

    def iter_due_commands(
        self, now_ns: int, wall_time_s: float | None = None
    ) -> Iterator[JointCommand]:
        """Yield the due commands one at a time, so that each can be sent as soon as it is solved.

        An instant waits for its reference; when none has come for stale_after_periods gait
        periods (clock and wall time), the last command is held for it (stats.stale_holds),
        as it is at once for an instant that a later reference has passed over (references
        come in order: its own will never come). A bridge far behind (a lock-step walk that
        ran ahead of it) thus streams its backlog instead of solving all of it before sending
        the first; the state advances before each yield, so stopping early loses nothing.
        Instants to be held more than catch_up_periods behind now are jumped over to the
        latest due instant (stats.jumped_instants): the work of a call is bounded by the
        references kept, never by how far the clock is ahead.
        """
        wall = time.monotonic() if wall_time_s is None else wall_time_s
        if self._next_ns is None or not self._references:
            return
        while self._next_ns <= now_ns:
            t = self._next_ns
            reference = self._covering(t)
            if reference is None and t < self._references[0].t_ns:
                # its reference was dropped long ago: the instant is past, go to the oldest kept
                oldest = -(-self._references[0].t_ns // self.period_ns) * self.period_ns
                self.stats.skipped_instants += (oldest - t) // self.period_ns
                self._next_ns = oldest
                continue
            if reference is None:
                latest = self._references[-1]
                patience_ns = self.settings.stale_after_periods * latest.delta_ns
                passed_over = t < latest.t_ns  # a gap: a reference was lost or refused
                if not passed_over and t - latest.end_ns < self.settings.extrapolate_s * 1e9:
                    self.stats.extrapolated += 1
                    self._next_ns = t + self.period_ns
                    yield self._command(t, latest)
                    continue
                if not passed_over and (
                    now_ns - latest.end_ns <= patience_ns
                    or (wall - self._arrived_s) * 1e9 <= patience_ns
                ):
                    return  # its reference is on the way
                due = now_ns // self.period_ns * self.period_ns
                if due > t and now_ns - t > self.settings.catch_up_periods * latest.delta_ns:
                    # far behind: hold (or sample) the latest due instant, not every one
                    self.stats.jumped_instants += (due - t) // self.period_ns
                    self._next_ns = due
                    continue
                if self._last is None:
                    if not passed_over:
                        return
                    # nothing to hold yet: begin at the first instant of a later reference
                    self._next_ns = -(-latest.t_ns // self.period_ns) * self.period_ns
                    self.stats.skipped_instants += (self._next_ns - t) // self.period_ns
                    continue
                self.stats.stale_holds += 1
                command = JointCommand(
                    t,
                    self._last.positions,
                    {k: 0.0 for k in self._last.velocities},
                    self._last.targets,
                    self._last.ik,
                    {},
                    self._last.target_yaws,
                )
                self._last = command
            else:
                command = self._command(t, reference)
            self._next_ns = t + self.period_ns
            yield command

    def command_at(self, sample_ns: int, stamp_ns: int | None = None) -> JointCommand | None:
        """The command for any instant, off the grid: a robot's packet answered.

        The targets of sample_ns (on a NAO: the packet's stamp plus one LoLA cycle, when the
        command takes effect), from the reference that covers it; past the latest
        reference's t_{k+1}, within extrapolate_s, from that reference (its preview); before
        the first reference, that reference's t_k (the standing start); otherwise (the
        references stalled) the last command held (stats.stale_holds). The command is stamped
        stamp_ns (default sample_ns). None before the first reference.
        """
        if not self._references:
            return None
        stamp = sample_ns if stamp_ns is None else stamp_ns
        reference = self._covering(sample_ns)
        if reference is None:
            latest = self._references[-1]
            if sample_ns < self._references[0].t_ns:
                reference = self._references[0]
                sample_ns = reference.t_ns
            elif latest.end_ns <= sample_ns < latest.end_ns + self.settings.extrapolate_s * 1e9:
                self.stats.extrapolated += 1
                reference = latest
            else:
                self.stats.stale_holds += 1
                return self.hold_last(stamp)
        command = self._command(sample_ns, reference)
        if stamp != command.t_ns:
            command = replace(command, t_ns=stamp)
            self._last = command
        return command

    def _command(self, t_ns: int, reference: GaitReference) -> JointCommand:
        com, left, right = reference.sample(t_ns)  # fresh arrays
        com[2] += self.settings.com_height_offset_m
        yaws = reference.sample_yaws(t_ns)
        result = self.ik.solve(com, (*left, yaws[0]), (*right, yaws[1]), initial=self._last_ik)
        self.stats.ik_times_s.append(result.solve_time_s)
        self._last_ik = result
        stats = self.stats
        stats.commands += 1
        yaw_errors = (
            wrap_angle(result.sole_yaws_rad[0] - yaws[0]),
            wrap_angle(result.sole_yaws_rad[1] - yaws[1]),
        )
        stats.sole_yaw_errors.append((t_ns, *yaw_errors))
        stats.max_sole_yaw_error_rad = max(
            stats.max_sole_yaw_error_rad, abs(yaw_errors[0]), abs(yaw_errors[1])
        )
        if not result.reachable:
            stats.unreachable += 1
            stats.last_reason = result.reason
        elif not result.converged:
            stats.not_converged += 1
        else:
            stats.max_sole_error_m = max(stats.max_sole_error_m, result.sole_position_error_m)
            stats.max_com_error_m = max(stats.max_com_error_m, result.com_error_m)
        previous = None if self._last is None else self._last.positions  # read by name
        limited = enforce_limits(previous, result.joint_angles, self.period_ns * 1e-9)
        if limited.bound:
            stats.limited_commands += 1
            for name in limited.bound:
                stats.limited_joints[name] = stats.limited_joints.get(name, 0) + 1
        positions = joint_state_angles(limited.positions, self.upper_body)
        velocities = {name: limited.velocities.get(name, 0.0) for name in positions}
        command = JointCommand(
            t_ns, positions, velocities, (com, left, right), result, dict(limited.bound), yaws
        )
        self._last = command
        return command


class StiffnessRamp:
    """Motor stiffness ramped linearly toward a target: up at start, down on stop or fall."""

    def __init__(self, maximum: float = 1.0, ramp_s: float = 1.0) -> None:
        self.maximum = float(maximum)
        self.ramp_s = max(float(ramp_s), 0.0)  #: 0 to `maximum` (0: at once)
        self.level = 0.0
        self.target = 0.0
        self._t_s: float | None = None

    def start(self) -> None:
        """Ramp up to the maximum."""
        self.target = self.maximum

    def stop(self) -> None:
        """Ramp down to zero (stop or fall)."""
        self.target = 0.0

    def seconds_to_zero(self) -> float:
        """How long ramping down from the current level takes [s]."""
        return self.ramp_s * self.level / self.maximum if self.maximum > 0.0 else 0.0

    def at(self, t_s: float) -> float:
        """The stiffness at t_s (time moves forward only)."""
        elapsed = 0.0 if self._t_s is None else max(t_s - self._t_s, 0.0)
        self._t_s = t_s if self._t_s is None else max(self._t_s, t_s)
        if self.ramp_s == 0.0:
            self.level = self.target
        elif self.level < self.target:
            self.level = min(self.target, self.level + self.maximum * elapsed / self.ramp_s)
        else:
            self.level = max(self.target, self.level - self.maximum * elapsed / self.ramp_s)
        return self.level
