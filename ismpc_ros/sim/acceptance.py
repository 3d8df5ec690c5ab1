"""The acceptance figures of the MuJoCo NAO body (doc/simulator.md), printed as JSON.

``python -m ismpc_ros.sim.acceptance [--walk-s T] [--sweep] [--estimator]``:

- standing 10 s in the bridge's posture: fall, CoM drift;
- a forward walk at 0.1 m/s with STA (package URDF, then the public nao_v50.urdf as the body):
  fall, mean forward speed and its ratio to the command, CoM tracking error against the
  bridge's CoM target (median, p99, max; measured from the support sole), per-stance foot slip;
- NAO's demo push (robots.get_robot("nao").demo_push, at the torso) while walking, with and
  without STA;
- with --sweep, forward and backward pushes of 24 and 36 N (0.1 s at 2.7 s, at the torso) with
  and without STA, and the same pushes on the LIP alone for comparison;
- with --estimator, the walks and the demo push with STA again, closed on the state estimator
  (leg odometry from the body's sensors, robots/nao/leg_odometry.py) instead of the ground
  truth, with the estimate's CoM and velocity errors against the body's truth.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from ..core.simulation import Push, simulate
from ..core.sta import StepTimingAdapter
from ..robots import get_robot, load_robot
from .bench_body import PUBLIC_URDF, standing_drift
from .body_loop import BodyWalkSettings, run_body_walk

#: the push point: the centre of the torso's strike box, in the torso frame [m] (body.py)
TORSO_POINT_M = (-0.01, 0.0, 0.065)

_FIGURES = (
    "fell",
    "failure",
    "walked_s",
    "mean_speed_mps",
    "speed_ratio",
    "com_error_mm",
    "prediction_error_mm",
    "slip_mm",
    "stances",
    "joint_error_deg",
    "zmp_error_mm",
    "estimator_com_error_mm",
    "estimator_velocity_error_mps",
)


def walk_figures(settings: BodyWalkSettings) -> dict[str, Any]:
    """One walk's acceptance figures and its wall time."""
    started = time.perf_counter()
    result = run_body_walk(settings)
    row = {name: result.get(name) for name in _FIGURES}
    row["wall_s"] = round(time.perf_counter() - started, 2)
    return row


def lip_push(force_x_n: float, sta: bool, duration_s: float = 6.0) -> str | None:
    """The LIP alone under the same push (its failure, None when it walks on)."""
    config = load_robot("nao")
    result = simulate(
        config,
        duration_s,
        (0.1, 0.0),
        Push((force_x_n, 0.0), 2.7, 0.1),
        StepTimingAdapter(config) if sta else None,
    )
    return result.failure_reason if result.fell else None


def main(argv: list[str] | None = None) -> int:
    """Print the acceptance figures (JSON)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--walk-s", type=float, default=20.0)
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--estimator", action="store_true")
    parser.add_argument(
        "--velocity-fusion",
        type=float,
        default=0.0,
        metavar="S",
        help="with --estimator: its CoM velocity fused with the accelerometer (time constant)",
    )
    args = parser.parse_args(argv)
    fx, fy, start, duration = get_robot("nao").demo_push
    push = (fx, fy, start, duration)
    walk = BodyWalkSettings(duration_s=args.walk_s)
    report: dict[str, Any] = {
        "standing": standing_drift(10.0),
        "walk": walk_figures(walk),
        "walk_public_urdf": walk_figures(
            BodyWalkSettings(duration_s=args.walk_s, urdf_path=PUBLIC_URDF)
        ),
        "demo_push": {
            "force_n": [fx, fy],
            "start_s": start,
            "duration_s": duration,
            "point": "torso",
        },
        "walk_push_sta": walk_figures(
            BodyWalkSettings(duration_s=args.walk_s, push=push, push_point_m=TORSO_POINT_M)
        ),
        "walk_push_no_sta": walk_figures(
            BodyWalkSettings(
                duration_s=args.walk_s, push=push, push_point_m=TORSO_POINT_M, sta=False
            )
        ),
        "lip_demo_push": {"sta": lip_push(fx, True), "no_sta": lip_push(fx, False)},
    }
    if args.estimator:
        estimated = {
            "state_source": "estimator",
            "velocity_fusion_time_constant_s": args.velocity_fusion,
        }
        report["estimator"] = {
            "walk": walk_figures(BodyWalkSettings(duration_s=args.walk_s, **estimated)),
            "walk_public_urdf": walk_figures(
                BodyWalkSettings(duration_s=args.walk_s, urdf_path=PUBLIC_URDF, **estimated)
            ),
            "walk_push_sta": walk_figures(
                BodyWalkSettings(
                    duration_s=args.walk_s, push=push, push_point_m=TORSO_POINT_M, **estimated
                )
            ),
        }
    if args.sweep:
        sweep = {}
        for force in (24.0, 36.0, -24.0, -36.0):
            for sta in (True, False):
                row = walk_figures(
                    BodyWalkSettings(
                        duration_s=6.0,
                        push=(force, 0.0, start, duration),
                        push_point_m=TORSO_POINT_M,
                        sta=sta,
                    )
                )
                sweep[f"{force:+g} N {'sta' if sta else 'no sta'}"] = {
                    "body": row["failure"],
                    "lip": lip_push(force, sta),
                }
        report["push_sweep"] = sweep
    print(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
