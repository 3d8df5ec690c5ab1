"""The walk's footstep schedule: realized footsteps, upcoming candidates and their timing.

The schedule is the mutable state the control loop owns. Each tick it hands out an immutable
:class:`~ismpc_ros.core.footsteps.FootstepPlan` window covering the control horizon plus a
preview for the anticipative tail; it moves a candidate into the realized footsteps when it
lands, and applies timing adaptations (the current step ends at a new time, later timestamps
shift by the same amount).

Without a candidate generator the schedule follows a finite (external) plan, and the plan ends
standing. As soon as the window would reach past the plan's last footstep (t + T_c + preview),
the schedule appends

- a closing footstep beside the last one, at the nominal separation ell on the other side in
  the last footstep's frame and parallel to it, one single support T_ss after the last double
  support (unless the last two footsteps are already side by side, within
  SIDE_BY_SIDE_TOLERANCE_M and SIDE_BY_SIDE_TOLERANCE_RAD);
- then the standing footstep: the midpoint of the two feet, oriented midway between them, on
  the side of the footstep before it (footsteps.py), whose ramp of T_ds, starting when the last
  double support ends, slides the ZMP region to the midpoint, where it stays. No foot swings
  toward it.

Their positions follow the realized footsteps: when a footstep lands, the closing footstep is
placed beside it and the standing footstep midway between the feet. The window then always holds
what IS-MPC's stability constraint needs: candidates through the horizon and the tail preview,
or a plan that ends at rest. A new plan given while standing resumes the walk (set_candidates).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .candidate_generator import CandidateFootstep, VelocityFootstepGenerator
from .config import RobotConfig
from .errors import PlanError
from .footsteps import RIGHT, FootstepPlan, side_name, wrap_angle

#: landing happens at the first tick not earlier than the timestamp minus this [s]
LANDING_TOLERANCE_S = 1e-9
#: a finite plan's last two footsteps are side by side (no closing step) when the last one is
#: within this distance, on each axis, of the nominal placement beside the one before [m]
SIDE_BY_SIDE_TOLERANCE_M = 5e-3
#: ... and within this yaw of it [rad]
SIDE_BY_SIDE_TOLERANCE_RAD = 1e-2


@dataclass(frozen=True)
class MergedPlan:
    """What set_candidates would make of an external plan: the schedule after it.

    Attributes:
        previous, support: footsteps j = -1, 0 (changed only when the plan resumes a walk
            that stands).
        support_touchdown_time_s: touch-down time of the support foot [s].
        candidates: footsteps j = 1, 2, ...: the kept current target (if any), then the new.
        num_kept: how many of the candidates were kept (0 or 1).
        indices: index in the given plan of each new candidate.
        resumed: the walk stood at rest and starts again with this plan.
        retargeted: the plan's first new footstep replaces the current swing target (same
            foot, landing later).

    """

    previous: CandidateFootstep
    support: CandidateFootstep
    support_touchdown_time_s: float
    candidates: tuple[CandidateFootstep, ...]
    num_kept: int
    indices: tuple[int, ...]
    resumed: bool
    retargeted: bool


def side_by_side(
    config: RobotConfig, before: CandidateFootstep, footstep: CandidateFootstep
) -> bool:
    """True when `footstep` is beside `before`: other side, |dx|, |dy - s ell| within tolerance.

    y points left: a left footstep (s = +1) is beside a right one at y + ell, in the frame of
    `before` (and with its yaw, within SIDE_BY_SIDE_TOLERANCE_RAD).
    """
    dx, dy = footstep.x_m - before.x_m, footstep.y_m - before.y_m
    if before.yaw_rad != 0.0 or footstep.yaw_rad != 0.0:  # in the frame of `before`
        c, s = math.cos(before.yaw_rad), math.sin(before.yaw_rad)
        dx, dy = c * dx + s * dy, c * dy - s * dx
        if abs(wrap_angle(footstep.yaw_rad - before.yaw_rad)) > SIDE_BY_SIDE_TOLERANCE_RAD:
            return False
    return (
        footstep.side == -before.side
        and abs(dx) <= SIDE_BY_SIDE_TOLERANCE_M
        and abs(dy - footstep.side * config.foot_separation_m) <= SIDE_BY_SIDE_TOLERANCE_M
    )


def beside(config: RobotConfig, footstep: CandidateFootstep, side: int) -> tuple[float, float]:
    """(x, y) [m] of the nominal footstep on `side` beside `footstep`, in its frame: ell apart."""
    ell = side * config.foot_separation_m
    if footstep.yaw_rad == 0.0:
        return footstep.x_m, footstep.y_m + ell
    yaw = footstep.yaw_rad
    return footstep.x_m - math.sin(yaw) * ell, footstep.y_m + math.cos(yaw) * ell


def mean_yaw(a_rad: float, b_rad: float) -> float:
    """The orientation midway between two yaws [rad] (along the shorter way)."""
    if a_rad == b_rad:
        return a_rad
    return a_rad + 0.5 * wrap_angle(b_rad - a_rad)


def _finite_footstep(fs: CandidateFootstep) -> bool:
    return all(
        math.isfinite(v) for v in (fs.x_m, fs.y_m, fs.landing_time_s, fs.ds_end_time_s, fs.yaw_rad)
    )


class GaitSchedule:
    """Footsteps j = -1, 0 (realized) and j = 1.. (candidates) of a walk."""

    def __init__(
        self,
        config: RobotConfig,
        previous: CandidateFootstep,
        support: CandidateFootstep,
        generator: VelocityFootstepGenerator | None = None,
    ) -> None:
        self._config = config
        self.previous = previous
        self.support = support
        #: actual touch-down time of the support foot (the DS ramp may be re-timed by STA) [s]
        self.support_touchdown_time_s = support.landing_time_s
        self.generator = generator
        self._upcoming: list[CandidateFootstep] = []
        self._generated = 0  # trailing candidates that close a finite plan (closing, standing)
        self._plan: FootstepPlan | None = None  # cached window, dropped on every change

    @classmethod
    def standing_start(
        cls,
        config: RobotConfig,
        generator: VelocityFootstepGenerator | None = None,
        start_time_s: float = 0.0,
        first_support_side: int = RIGHT,
    ) -> GaitSchedule:
        """A walk that starts at rest with the feet side by side at x = 0, around y = 0.

        The plan reads as if the first support foot had just landed at `start_time_s`: its
        double support ramp slides the ZMP region from the other foot to it. The CoM and the ZMP
        start at the midpoint between the feet (which lies in the double-support hull), and the
        first sample moves the ZMP into the sliding region.
        """
        half = 0.5 * config.foot_separation_m
        support = CandidateFootstep(
            0.0,
            first_support_side * half,
            first_support_side,
            start_time_s,
            start_time_s + config.double_support_duration_s,
        )
        previous = CandidateFootstep(
            0.0,
            -first_support_side * half,
            -first_support_side,
            start_time_s - config.step_duration_s,
            start_time_s - config.single_support_duration_s,
        )
        return cls(config, previous, support, generator)

    # --- candidates ---------------------------------------------------------------------------
    @property
    def upcoming(self) -> tuple[CandidateFootstep, ...]:
        """Candidate footsteps j = 1, 2, ... currently held."""
        return tuple(self._upcoming)

    @property
    def is_standing(self) -> bool:
        """True when the walk has ended: the support footstep is a finite plan's standing one."""
        return self.support.side == self.previous.side

    @property
    def next_is_standing(self) -> bool:
        """True when footstep j = 1 is the standing footstep (it is no step: no foot lands)."""
        return bool(self._upcoming) and self._upcoming[0].side == self.support.side

    def set_candidates(self, footsteps: Sequence[CandidateFootstep], keep_next: bool) -> None:
        """Replace the candidates (for an external plan); optionally keep the current target.

        What the schedule becomes is merge()'s: read it for the rules.

        Raises:
            PlanError: naming the footstep of the plan that cannot follow (see merge()).

        """
        merged = self.merge(footsteps, keep_next)
        self.previous, self.support = merged.previous, merged.support
        self.support_touchdown_time_s = merged.support_touchdown_time_s
        self._upcoming = list(merged.candidates)
        self._generated = 0
        self._plan = None

    def stop_after_next(self) -> None:
        """End the walk: the current target lands, the other foot closes beside it, it stands.

        The candidates after j = 1 go and nothing extends the plan any more; the closing and
        standing footsteps of a finite plan follow (see the module's docstring).
        """
        self.generator = None
        self.set_candidates([], keep_next=True)

    def merge(self, footsteps: Sequence[CandidateFootstep], keep_next: bool) -> MergedPlan:
        """The schedule that set_candidates(footsteps, keep_next) would make (nothing changes).

        - With keep_next, the current target j = 1 is kept (unless it is the standing footstep)
          and footsteps of the plan landing no later than it are skipped: they restate what is
          committed. A first new footstep on the kept target's side (landing later) is the
          same swing foot: it replaces the kept target (the plan re-targets the swing), landing
          no later than T_s_max after the support's touch-down (the longest step STA allows;
          later, it lands then, with its double support duration kept).
        - The kept target's double support is cut to the candidate share nu of its step when
          the plan's first footstep comes sooner (the window stays valid).
        - The walk stands at rest (the support is the standing footstep): the plan resumes it.
          The foot on the side opposite to the plan's first footstep supports; its double
          support ramp slides the ZMP region from the midpoint to it over the first step, of
          the candidate duration T_s before the first landing (not before the standing ramp
          has ended).

        Raises:
            PlanError: a footstep is not finite, its timestamp does not follow the one before,
                it lands before the double support before it ends, or sides do not alternate.

        """
        previous, support = self.previous, self.support
        touchdown = self.support_touchdown_time_s
        resumed = retargeted = False
        upcoming = self._upcoming
        kept = [upcoming[0]] if keep_next and upcoming and upcoming[0].side != support.side else []
        new: list[CandidateFootstep] = []
        indices: list[int] = []
        for i, fs in enumerate(footsteps):
            if not _finite_footstep(fs) or fs.side not in (1, -1):
                raise PlanError(f"footstep {fs} is not finite or its side is not +-1", i)
            if kept and not new and fs.landing_time_s <= kept[0].landing_time_s:
                continue  # the external plan restates a footstep already committed
            if kept and not new and fs.side == kept[0].side:
                kept, retargeted = [], True  # the same swing foot, landing later
                latest = touchdown + self._config.step_duration_max_s
                if fs.landing_time_s > latest + LANDING_TOLERANCE_S:
                    # the step under way lasts T_s_max at most (as STA would have it)
                    fs = replace(
                        fs,
                        landing_time_s=latest,
                        ds_end_time_s=fs.ds_end_time_s - (fs.landing_time_s - latest),
                    )
            if not new and not kept and self.is_standing:
                resumed = True
                previous, support, touchdown = self._resumed_support(fs, i)
            before = new[-1] if new else (kept[-1] if kept else support)
            if not fs.landing_time_s > before.landing_time_s:
                raise PlanError(
                    f"timestamp {fs.landing_time_s:.6f} s does not follow "
                    f"{before.landing_time_s:.6f} s",
                    i,
                )
            if fs.side == before.side:
                raise PlanError(
                    f"side {fs.side} ({side_name(fs.side)}) repeats the side of the "
                    "footstep before it (sides alternate)",
                    i,
                )
            if fs.ds_end_time_s < fs.landing_time_s:
                raise PlanError(
                    f"ds_end_time_s {fs.ds_end_time_s:.6f} s comes before its "
                    f"landing at {fs.landing_time_s:.6f} s",
                    i,
                )
            if new or not kept:
                if fs.landing_time_s < before.ds_end_time_s:
                    raise PlanError(
                        f"landing_time_s {fs.landing_time_s:.6f} s comes before the "
                        f"double support before it ends "
                        f"({before.ds_end_time_s:.6f} s)",
                        i,
                    )
            else:  # the kept target's double support ends by the plan's first landing
                share = self._config.double_support_ratio
                limit = before.landing_time_s + share * (fs.landing_time_s - before.landing_time_s)
                if before.ds_end_time_s > limit:
                    kept = [replace(before, ds_end_time_s=limit)]
            new.append(fs)
            indices.append(i)
        return MergedPlan(
            previous,
            support,
            touchdown,
            (*kept, *new),
            len(kept),
            tuple(indices),
            resumed,
            retargeted,
        )

    def _resumed_support(
        self, first: CandidateFootstep, index: int
    ) -> tuple[CandidateFootstep, CandidateFootstep, float]:
        """(previous, support, touchdown) that start a walk from rest toward `first`.

        The previous footstep is the standing one (the midpoint, where the ZMP region is); the
        support is the foot opposite to `first`, the other one being 2 x midpoint - the foot
        beside it.
        """
        cfg = self._config
        standing, foot = self.support, self.previous
        feet = {
            foot.side: (foot.x_m, foot.y_m, foot.yaw_rad),
            -foot.side: (
                2.0 * standing.x_m - foot.x_m,
                2.0 * standing.y_m - foot.y_m,
                standing.yaw_rad + wrap_angle(standing.yaw_rad - foot.yaw_rad)
                if standing.yaw_rad != foot.yaw_rad
                else foot.yaw_rad,
            ),
        }
        start = max(first.landing_time_s - cfg.step_duration_s, standing.ds_end_time_s)
        if not first.landing_time_s > start:
            raise PlanError(
                f"landing_time_s {first.landing_time_s:.6f} s comes before the "
                f"standing double support ends ({standing.ds_end_time_s:.6f} s)",
                index,
            )
        x, y, yaw = feet[-first.side]
        support = CandidateFootstep(
            x,
            y,
            -first.side,
            start,
            start + cfg.double_support_ratio * (first.landing_time_s - start),
            yaw,
        )
        previous = replace(standing, side=first.side)
        return previous, support, start

    def regenerate_after_next(self) -> None:
        """Drop candidates after the current swing target (j >= 2), e.g. on a new velocity."""
        del self._upcoming[1:]
        self._generated = min(self._generated, len(self._upcoming))
        self._plan = None

    def _extend_until(self, until_s: float, now_s: float) -> None:
        if self.generator is None:
            self._close_finite_plan(until_s, now_s)
            return
        if self._generated:  # a generator again: the end of the finite plan is no more
            del self._upcoming[len(self._upcoming) - self._generated :]
            self._generated = 0
            self._plan = None
        last = self._upcoming[-1] if self._upcoming else self.support
        if last.landing_time_s >= until_s:
            return
        # extend one step beyond what is needed so that windows change only once per step
        while last.landing_time_s < until_s + self._config.step_duration_s:
            last = self.generator.following(last)
            self._upcoming.append(last)
        self._plan = None

    def _close_finite_plan(self, until_s: float, now_s: float) -> None:
        """Append the closing and standing footsteps once the plan ends before until_s [s].

        Nothing lands before now_s [s]: a plan closed late starts its closing step then.
        """
        chain = [self.previous, self.support, *self._upcoming]
        before, last = chain[-2], chain[-1]
        if last.side == before.side or last.landing_time_s >= until_s:
            return  # already ends standing, or the plan still covers the preview
        cfg = self._config
        added = 0
        if not side_by_side(cfg, before, last):
            landing = max(last.ds_end_time_s, now_s) + cfg.single_support_duration_s
            closing = CandidateFootstep(
                *beside(cfg, last, -last.side),
                -last.side,
                landing,
                landing + cfg.double_support_duration_s,
                last.yaw_rad,
            )
            self._upcoming.append(closing)
            before, last = last, closing
            added += 1
        landing = max(last.ds_end_time_s, now_s)
        self._upcoming.append(
            CandidateFootstep(
                0.5 * (before.x_m + last.x_m),
                0.5 * (before.y_m + last.y_m),
                last.side,
                landing,
                landing + cfg.double_support_duration_s,
                mean_yaw(before.yaw_rad, last.yaw_rad),
            )
        )
        self._generated += added + 1
        self._plan = None

    def _place_generated(self) -> None:
        """Closing footstep beside the footstep before it, standing one midway between feet."""
        if not self._generated:
            return
        chain = [self.previous, self.support, *self._upcoming]
        first = len(chain) - self._generated
        for i in range(max(first, 2), len(chain)):
            fs, before = chain[i], chain[i - 1]
            if fs.side == before.side:  # standing: the midpoint of the two feet
                other = chain[i - 2]
                chain[i] = replace(
                    fs,
                    x_m=0.5 * (before.x_m + other.x_m),
                    y_m=0.5 * (before.y_m + other.y_m),
                    yaw_rad=mean_yaw(other.yaw_rad, before.yaw_rad),
                )
            else:  # closing: beside the footstep before it, parallel to it
                x, y = beside(self._config, before, fs.side)
                chain[i] = replace(fs, x_m=x, y_m=y, yaw_rad=before.yaw_rad)
        self._upcoming = chain[2:]

    def window(self, t_s: float) -> FootstepPlan:
        """The plan the controller sees at time t_s: realized footsteps and enough candidates.

        The same object is returned for as long as the schedule does not change, which lets
        the controller cache what depends on the plan only.
        """
        cfg = self._config
        self._extend_until(t_s + cfg.horizon_s + cfg.tail_preview_s, t_s)
        if self._plan is None:
            self._plan = self._make_plan()
        return self._plan

    def _make_plan(self) -> FootstepPlan:
        footsteps = (self.previous, self.support, *self._upcoming)
        table = np.array(
            [(fs.x_m, fs.y_m, fs.side, fs.landing_time_s, fs.ds_end_time_s) for fs in footsteps]
        )
        yaws = [fs.yaw_rad for fs in footsteps]
        return FootstepPlan(
            positions_in_world=table[:, :2],
            sides=table[:, 2].astype(int),
            landing_times_s=table[:, 3],
            ds_end_times_s=table[:, 4],
            yaws_in_world_rad=np.array(yaws) if any(y != 0.0 for y in yaws) else None,
        )

    # --- events -------------------------------------------------------------------------------
    def landing_due(self, t_s: float) -> bool:
        """True when the next footstep's timestamp has been reached at t_s."""
        return bool(self._upcoming) and (
            t_s >= self._upcoming[0].landing_time_s - LANDING_TOLERANCE_S
        )

    def land(self, x_m: float, y_m: float) -> CandidateFootstep:
        """The swing foot touches down at (x_m, y_m) [m]: footstep j = 1 becomes j = 0.

        The standing footstep is no foot: it "lands" where it is (the midpoint of the feet)
        whatever (x_m, y_m), when its ramp starts.
        """
        if not self._upcoming:
            raise PlanError("no candidate footstep left to land")
        target = self._upcoming.pop(0)
        self._generated = min(self._generated, len(self._upcoming))
        if target.side == self.support.side:
            landed = target
        else:
            landed = replace(target, x_m=float(x_m), y_m=float(y_m))
        self.previous, self.support = self.support, landed
        self.support_touchdown_time_s = landed.landing_time_s
        self._place_generated()
        self._plan = None
        # extend now, so that the window changes once per step (at landing) and not again
        # a few ticks later
        self._extend_until(
            landed.landing_time_s
            + self._config.horizon_s
            + self._config.tail_preview_s
            + self._config.step_duration_s,
            landed.landing_time_s,
        )
        return landed

    def shift_next_landing(
        self,
        new_landing_time_s: float,
        in_double_support: bool,
        following_step_s: tuple[float, float] | None = None,
    ) -> float:
        """Set t_s^1 to a new time; later timestamps shift by the same amount.

        In double support the current double support ramp is re-timed with it (the single
        support duration of the current step is kept), which is the parametrization of the
        paper's feasibility bounds (14)-(15). With following_step_s = (T_s, T_ds) [s], the step
        that starts at t_s^1 is resized (the Sect. V-C rule adapting the next step). The times
        are FootstepPlan.retimed's. Returns the shift applied to t_s^1 [s].
        """
        if not self._upcoming:
            return 0.0
        shift = float(new_landing_time_s) - self._upcoming[0].landing_time_s
        if shift == 0.0 and following_step_s is None:
            return 0.0
        # one mechanism for the schedule and for plans: re-time the plan, read its times back
        base = self._plan if self._plan is not None else self._make_plan()
        retimed = base.retimed(new_landing_time_s, in_double_support, following_step_s)
        landing, ds_end = retimed.landing_times_s.tolist(), retimed.ds_end_times_s.tolist()
        self.support = replace(self.support, landing_time_s=landing[1], ds_end_time_s=ds_end[1])
        self._upcoming = [
            replace(fs, landing_time_s=ts, ds_end_time_s=te)
            for fs, ts, te in zip(self._upcoming, landing[2:], ds_end[2:])
        ]
        self._plan = retimed  # what _make_plan would now build
        return shift


def twist_footsteps(
    config: RobotConfig,
    velocity_mps: tuple[float, float],
    yaw_rate_rad_s: float,
    num_steps: int,
    first_support_side: int = RIGHT,
) -> list[CandidateFootstep]:
    """The first num_steps footsteps j = 1.. of a walk from rest at a constant twist.

    The velocity (vx, vy) [m/s] and yaw rate [rad/s] are in the robot's base frame, as for
    VelocityFootstepGenerator, from GaitSchedule.standing_start; given to ClosedLoop as its
    footstep_plan (or follow_plan), the walk ends standing after them.
    """
    generator = VelocityFootstepGenerator(config, velocity_mps, yaw_rate_rad_s)
    last = GaitSchedule.standing_start(config, first_support_side=first_support_side).support
    out = []
    for _ in range(int(num_steps)):
        last = generator.following(last)
        out.append(last)
    return out


def turn_in_place_footsteps(
    config: RobotConfig, angle_rad: float, first_support_side: int = RIGHT
) -> list[CandidateFootstep]:
    """Footsteps that turn a robot at rest by angle_rad [rad] on the spot (positive: left).

    The fewest steps within max_step_yaw_rad, each turning by the same amount; the finite plan
    closes with the other foot parallel to the last one, so both feet end at the angle.
    """
    limit = config.max_step_yaw_rad
    if not (math.isfinite(angle_rad) and limit > 0.0):
        raise PlanError(f"cannot turn by {angle_rad!r} rad with max_step_yaw_rad = {limit:g}")
    steps = max(int(math.ceil(abs(angle_rad) / limit - 1e-12)), 1)
    yaw_rate = angle_rad / (steps * config.step_duration_s)
    return twist_footsteps(config, (0.0, 0.0), yaw_rate, steps, first_support_side)
