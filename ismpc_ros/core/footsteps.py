"""Footstep plans: realized footsteps j = -1, 0 and candidate footsteps j = 1..N with timing.

Each footstep j carries its position in the world frame (x, y), its orientation theta_j (yaw
about the world z axis, 0 when the plan gives none), its side (+1 left, -1 right), its
timestamp t_s^j (touch-down, start of double support) and the end of the double support of the
step it starts, t_s^j + T_ds^j. Step j lasts from t_s^j to t_s^{j+1}. During the double support
of step j the ZMP region slides from footstep j-1 to footstep j (eq. (1) of the paper); with
yaw, the region is the set of points (1 - sigma) (p^{j-1} + R_{j-1} u) + sigma (p^j + R_j u), u
in the footprint box (doc/turning.md).

A plan whose footsteps all have zero yaw is a straight plan: every controller then runs the
paper's per-axis formulation unchanged (bit for bit).

A finite plan ends standing: its last row may be a *standing footstep*, on the same side as the
footstep before it (the only place where sides do not alternate). It is no step: it sits at the
midpoint of the two feet, its ramp slides the ZMP region there, and no foot swings toward it.
IS-MPC holds it fixed (it is not a decision variable) and the feasibility region treats it so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import PlanError

LEFT = 1
RIGHT = -1


def side_name(side: int) -> str:
    """'left' or 'right' for a side sign."""
    return "left" if side == LEFT else "right"


@dataclass(frozen=True)
class FootstepPlan:
    """Footsteps j = -1, 0, 1, ..., N as arrays; row i holds footstep j = i - 1.

    Attributes:
        positions_in_world: shape (N + 2, 2), (x, y) of each footstep [m].
        sides: shape (N + 2,), +1 left, -1 right.
        landing_times_s: shape (N + 2,), timestamps t_s^j [s], strictly increasing.
        ds_end_times_s: shape (N + 2,), end of double support t_s^j + T_ds^j [s].
        yaws_in_world_rad: shape (N + 2,), orientation theta_j of each footstep about the
            world z axis [rad]; None for a straight plan (every yaw 0).

    """

    positions_in_world: np.ndarray
    sides: np.ndarray
    landing_times_s: np.ndarray
    ds_end_times_s: np.ndarray
    yaws_in_world_rad: np.ndarray | None = None

    @property
    def yaws_rad(self) -> np.ndarray:
        """theta_j of every footstep, shape (N + 2,) [rad] (zeros for a straight plan)."""
        if self.yaws_in_world_rad is None:
            return np.zeros(self.landing_times_s.shape[0])
        return self.yaws_in_world_rad

    @property
    def has_yaw(self) -> bool:
        """True when some footstep's yaw is not zero (the plan turns or is turned)."""
        yaws = self.yaws_in_world_rad
        return yaws is not None and bool(np.any(yaws != 0.0))

    @property
    def num_candidates(self) -> int:
        """Number N of candidate footsteps (j >= 1)."""
        return int(self.landing_times_s.shape[0]) - 2

    @property
    def ends_standing(self) -> bool:
        """True when the last row is a standing footstep (same side as the row before it)."""
        n = int(self.sides.shape[0])
        return n >= 2 and int(self.sides[-1]) == int(self.sides[-2])

    @property
    def num_steps(self) -> int:
        """Candidates j >= 1 that are steps (a standing footstep is not one)."""
        n = self.num_candidates
        return n - 1 if n > 0 and self.ends_standing else n

    @property
    def next_is_step(self) -> bool:
        """True when footstep j = 1 exists and is a step (a foot swings toward it)."""
        return self.num_steps > 0

    @property
    def next_landing_time_s(self) -> float:
        """t_s^1, the end of the current step [s] (infinite when no candidate is left)."""
        return float(self.landing_times_s[2]) if self.num_candidates > 0 else float("inf")

    @property
    def following_step_s(self) -> tuple[float, float] | None:
        """(T_s, T_ds) [s] of the step that starts at t_s^1, None without footstep j = 2."""
        if self.num_candidates < 2:
            return None
        landing = self.landing_times_s
        return float(landing[3] - landing[2]), float(self.ds_end_times_s[2] - landing[2])

    def validate(self) -> FootstepPlan:
        """Check shapes, finiteness, sides and timing; return self.

        Raises:
            PlanError: naming the offending footstep.

        """
        n = self.landing_times_s.shape[0]
        if n < 2:
            raise PlanError("a plan needs the two realized footsteps j = -1 and j = 0")
        if (
            self.positions_in_world.shape != (n, 2)
            or self.sides.shape != (n,)
            or (self.ds_end_times_s.shape != (n,))
            or (self.yaws_in_world_rad is not None and self.yaws_in_world_rad.shape != (n,))
        ):
            raise PlanError("positions, yaws, sides and times must describe the same footsteps")
        if self.yaws_in_world_rad is not None:
            bad = np.flatnonzero(~np.isfinite(self.yaws_in_world_rad))
            if bad.size:
                raise PlanError(
                    f"yaw {float(self.yaws_in_world_rad[bad[0]])!r} rad is not finite",
                    int(bad[0]) - 1,
                )
        landing, ds_end = self.landing_times_s, self.ds_end_times_s
        sides = self.sides
        if (
            np.isfinite(self.positions_in_world).all()
            and np.isfinite(landing).all()
            and np.isfinite(ds_end).all()
            and ((sides == LEFT) | (sides == RIGHT)).all()
            and (landing[1:] > landing[:-1]).all()
            and (ds_end >= landing).all()
            and (ds_end[:-1] <= landing[1:]).all()
        ):
            return self  # the usual case, checked at once; otherwise find the first culprit
        for i in range(n):
            if not np.all(np.isfinite(self.positions_in_world[i])):
                raise PlanError(
                    f"position {self.positions_in_world[i].tolist()} is not finite", i - 1
                )
            if not (np.isfinite(self.landing_times_s[i]) and np.isfinite(self.ds_end_times_s[i])):
                raise PlanError("timestamp is not finite", i - 1)
            if int(self.sides[i]) not in (LEFT, RIGHT):
                raise PlanError(
                    f"side {self.sides[i]!r} is neither +1 (left) nor -1 (right)", i - 1
                )
            if i > 0 and not self.landing_times_s[i] > self.landing_times_s[i - 1]:
                raise PlanError(
                    f"timestamp {self.landing_times_s[i]:.6f} s does not follow "
                    f"{self.landing_times_s[i - 1]:.6f} s (timestamps must increase)",
                    i - 1,
                )
            if self.ds_end_times_s[i] < self.landing_times_s[i]:
                raise PlanError("double support ends before the footstep lands", i - 1)
            if i + 1 < n and self.ds_end_times_s[i] > self.landing_times_s[i + 1]:
                raise PlanError("double support lasts beyond the next footstep", i - 1)
        return self

    def retimed(
        self,
        next_landing_time_s: float,
        in_double_support: bool,
        following_step_s: tuple[float, float] | None = None,
    ) -> FootstepPlan:
        """The plan with t_s^1 moved to next_landing_time_s [s].

        Later timestamps shift by the same amount and, in double support, so does the current
        ramp (GaitSchedule.shift_next_landing applies these times). With following_step_s =
        (T_s, T_ds) [s], the step that starts at t_s^1 then lasts T_s (t_s^2 - t_s^1) with a
        double support of T_ds, and the timestamps after it shift with t_s^2.
        """
        shift = float(next_landing_time_s) - self.next_landing_time_s
        first = 1 if in_double_support else 2
        landing = self.landing_times_s.copy()
        ds_end = self.ds_end_times_s.copy()
        landing[first:] += shift
        ds_end[first:] += shift
        if following_step_s is not None and landing.shape[0] > 3:
            duration, double_support = following_step_s
            ds_end[2] = landing[2] + double_support
            later = landing[2] + duration - landing[3]
            landing[3:] += later
            ds_end[3:] += later
        return FootstepPlan(
            self.positions_in_world, self.sides, landing, ds_end, self.yaws_in_world_rad
        )

    def is_double_support(self, t_s: float) -> bool:
        """True when t_s lies in the double support of the current step j = 0."""
        return bool(t_s < self.ds_end_times_s[1])

    def sliding_region_center(self, t_s: float | np.ndarray) -> np.ndarray:
        """Center of the sliding ZMP region of eq. (1) at time(s) t_s, shape (..., 2)."""
        t = np.asarray(t_s, dtype=float)
        sigma = ramp_weights(t[..., None], self.landing_times_s[1:], self.ds_end_times_s[1:])
        steps = np.diff(self.positions_in_world, axis=0)  # x^j - x^{j-1}, j = 0..N
        return self.positions_in_world[0] + sigma @ steps


def timing_adaptation(
    sent: FootstepPlan, adapted: FootstepPlan, tolerance_s: float = 1e-6
) -> tuple[float | None, tuple[float, float] | None]:
    """What STA changed in the plan it was sent: (new t_s^1, new (T_s, T_ds) of the next step).

    Each is None when STA kept it (within tolerance_s, which absorbs the nanosecond stamps of
    the messages). Comparing with the plan sent, not with whatever the schedule holds now,
    keeps a footstep plan received in between from being overwritten by the old timing.
    """
    landing = None
    if abs(adapted.next_landing_time_s - sent.next_landing_time_s) > tolerance_s:
        landing = adapted.next_landing_time_s
    following = adapted.following_step_s
    before = sent.following_step_s
    if following is None or (
        before is not None and max(abs(a - b) for a, b in zip(following, before)) <= tolerance_s
    ):
        following = None
    return landing, following


def ramp_weights(t_s: np.ndarray, start_s: np.ndarray, end_s: np.ndarray) -> np.ndarray:
    """The piecewise-linear sigmoid sigma(t, t_i, t_f) of eq. (2), broadcast over arrays."""
    width = np.maximum(end_s - start_s, 1e-12)
    return np.clip((t_s - start_s) / width, 0.0, 1.0)


def make_plan(
    positions_in_world: np.ndarray | list,
    sides: np.ndarray | list,
    landing_times_s: np.ndarray | list,
    ds_end_times_s: np.ndarray | list,
    yaws_in_world_rad: np.ndarray | list | None = None,
) -> FootstepPlan:
    """Build and validate a plan from array-likes (rows j = -1, 0, 1, ...); yaws [rad]."""
    try:
        raw_sides = np.asarray(sides, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"cannot read the sides as numbers: {exc}") from None
    bad = np.flatnonzero((raw_sides != LEFT) & (raw_sides != RIGHT))
    if bad.size:
        raise PlanError(
            f"side {float(raw_sides[bad[0]])!r} is neither +1 (left) nor -1 (right)",
            int(bad[0]) - 1,
        )
    try:
        plan = FootstepPlan(
            positions_in_world=np.asarray(positions_in_world, dtype=float).reshape(-1, 2),
            sides=raw_sides.astype(int),
            landing_times_s=np.asarray(landing_times_s, dtype=float),
            ds_end_times_s=np.asarray(ds_end_times_s, dtype=float),
            yaws_in_world_rad=(
                None
                if yaws_in_world_rad is None
                else np.asarray(yaws_in_world_rad, dtype=float).reshape(-1)
            ),
        )
    except (TypeError, ValueError) as exc:
        raise PlanError(f"cannot read the plan as numbers: {exc}") from None
    return plan.validate()


def wrap_angle(angle_rad: float) -> float:
    """The angle in [-pi, pi) [rad] (yaws are known modulo 2 pi; the one wrap of the package)."""
    return (float(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(angles_rad: np.ndarray) -> np.ndarray:
    """wrap_angle of every entry of an array [rad]."""
    return (np.asarray(angles_rad, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def rotation(yaw_rad: float) -> np.ndarray:
    """R(theta), the 2 x 2 rotation of a yaw [rad]: a footstep's frame in the world."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])
