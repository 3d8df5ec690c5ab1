"""The walk's footstep schedule: realized footsteps, upcoming candidates and their timing.

The schedule is the mutable state the control loop owns. Each tick it hands out an immutable
:class:`~ismpc_ros.core.footsteps.FootstepPlan` window covering the control horizon plus a
preview for the anticipative tail; it moves a candidate into the realized footsteps when it
lands, and applies timing adaptations (the current step ends at a new time, later timestamps
shift by the same amount).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from .candidate_generator import CandidateFootstep, VelocityFootstepGenerator
from .config import RobotConfig
from .errors import PlanError
from .footsteps import RIGHT, FootstepPlan

#: landing happens at the first tick not earlier than the timestamp minus this [s]
LANDING_TOLERANCE_S = 1e-9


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
        support = CandidateFootstep(0.0, first_support_side * half, first_support_side,
                                    start_time_s, start_time_s + config.double_support_duration_s)
        previous = CandidateFootstep(0.0, -first_support_side * half, -first_support_side,
                                     start_time_s - config.step_duration_s,
                                     start_time_s - config.single_support_duration_s)
        return cls(config, previous, support, generator)

    # --- candidates ---------------------------------------------------------------------------
    @property
    def upcoming(self) -> tuple[CandidateFootstep, ...]:
        """Candidate footsteps j = 1, 2, ... currently held."""
        return tuple(self._upcoming)

    def set_candidates(self, footsteps: Sequence[CandidateFootstep], keep_next: bool) -> None:
        """Replace the candidates (for an external plan); optionally keep the current target.

        Raises:
            PlanError: timestamps do not increase after the support footstep.

        """
        kept = self._upcoming[:1] if keep_next and self._upcoming else []
        new = list(kept)
        for fs in footsteps:
            last_time = new[-1].landing_time_s if new else self.support.landing_time_s
            if fs.landing_time_s <= last_time:
                if kept and fs.landing_time_s <= kept[0].landing_time_s:
                    continue  # the external plan restates footsteps already committed
                raise PlanError(
                    f"timestamp {fs.landing_time_s:.6f} s does not follow {last_time:.6f} s")
            new.append(fs)
        self._upcoming = new
        self._plan = None

    def regenerate_after_next(self) -> None:
        """Drop candidates after the current swing target (j >= 2), e.g. on a new velocity."""
        del self._upcoming[1:]
        self._plan = None

    def _extend_until(self, until_s: float) -> None:
        if self.generator is None:
            return
        last = self._upcoming[-1] if self._upcoming else self.support
        if last.landing_time_s >= until_s:
            return
        # extend one step beyond what is needed so that windows change only once per step
        while last.landing_time_s < until_s + self._config.step_duration_s:
            last = self.generator.following(last)
            self._upcoming.append(last)
        self._plan = None

    def window(self, t_s: float) -> FootstepPlan:
        """The plan the controller sees at time t_s: realized footsteps and enough candidates.

        The same object is returned for as long as the schedule does not change, which lets
        the controller cache what depends on the plan only.
        """
        cfg = self._config
        self._extend_until(t_s + cfg.horizon_s + cfg.tail_preview_s)
        if self._plan is None:
            self._plan = self._make_plan()
        return self._plan

    def _make_plan(self) -> FootstepPlan:
        table = np.array([(fs.x_m, fs.y_m, fs.side, fs.landing_time_s, fs.ds_end_time_s)
                          for fs in (self.previous, self.support, *self._upcoming)])
        return FootstepPlan(
            positions_in_world=table[:, :2],
            sides=table[:, 2].astype(int),
            landing_times_s=table[:, 3],
            ds_end_times_s=table[:, 4],
        )

    # --- events -------------------------------------------------------------------------------
    def landing_due(self, t_s: float) -> bool:
        """True when the next footstep's timestamp has been reached at t_s."""
        return bool(self._upcoming) and (
            t_s >= self._upcoming[0].landing_time_s - LANDING_TOLERANCE_S)

    def land(self, x_m: float, y_m: float) -> CandidateFootstep:
        """The swing foot touches down at (x_m, y_m): footstep j = 1 becomes j = 0."""
        if not self._upcoming:
            raise PlanError("no candidate footstep left to land")
        landed = replace(self._upcoming.pop(0), x_m=float(x_m), y_m=float(y_m))
        self.previous, self.support = self.support, landed
        self.support_touchdown_time_s = landed.landing_time_s
        self._plan = None
        # extend now, so that the window changes once per step (at landing) and not again
        # a few ticks later
        self._extend_until(landed.landing_time_s + self._config.horizon_s
                           + self._config.tail_preview_s + self._config.step_duration_s)
        return landed

    def shift_next_landing(self, new_landing_time_s: float, in_double_support: bool,
                           following_step_s: tuple[float, float] | None = None) -> float:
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
        self._upcoming = [replace(fs, landing_time_s=ts, ds_end_time_s=te)
                          for fs, ts, te in zip(self._upcoming, landing[2:], ds_end[2:])]
        self._plan = retimed  # what _make_plan would now build
        return shift
