"""NAO's graph on the wall clock against the simulated body, beside the sim-clock paced run.

``python -m ismpc_ros.research.bench_wall_clock [--runs N] [--duration-s T] [--push]`` runs,
alternately in the same session, two variants of the paced walk on the package's NAO body with
the state estimator, and prints JSON, one record per run and a summary per variant:

- ``wall``: a robot's clock (``demo --clock wall``): every node on the wall clock, the body
  stamping its packets in ROS time as nao_lola does and publishing no /clock, the estimator's
  timer the cycle source, the bridge following the latest reference's preview (the
  controller's plan for the next 6 periods) until the next reference comes;
- ``wall_no_rt``: the same at normal scheduling priority (SCHED_OTHER) for every process,
  what a user gets without CAP_SYS_NICE (nodes/realtime.py);
- ``wall_no_preview``: the same without the preview, the bridge extrapolating one period past
  the latest reference (what the wall-clock graph did before the preview);
- ``sim_paced``: the paced run on the body's /clock (the chain keyed by sim-time stamps), the
  bridge on the preview as on the wall clock.

Each record: walked or the fall's time and reason, the mean forward speed, the CoM tracking
error against the bridge's target (median, p99), the chain's latency (when the recorder heard
each cycle's ``reference`` after that cycle's stamp: median, p99, max; the recorder's own lag
is in it, and on a loaded machine it is most of it), the body's command latency (its packet
to the command answering it) and its late and missed commands, and the estimator's bridged
cycles. Figures from a loaded machine say so: its
figures vary from run to run; quote medians.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

VARIANTS: dict[str, dict[str, Any]] = {
    "wall": {"clock": "wall"},
    # without real-time scheduling of the real-time path (the body, the bridge, the
    # estimator, the MPC chain below them): every process at normal priority
    "wall_no_rt": {"clock": "wall", "realtime_priority": 0},
    # without the preview: one period of extrapolation past the latest reference
    "wall_no_preview": {
        "clock": "wall",
        "extra_parameters": {"reference_preview_steps": 0, "extrapolate_s": 0.05},
    },
    "sim_paced": {"clock": "sim"},
}


def chain_latency_ms(bag_path: str, origin_ns: int) -> dict[str, float]:
    """How long after its stamp the recorder heard each cycle's reference [ms]."""
    from ..tools.bag import BagReader

    late = []
    with BagReader(bag_path) as bag:
        for record in bag.messages(["/reference"]):
            stamp = record.message.header.stamp
            late.append(record.log_time_ns - (stamp.sec * 1_000_000_000 + stamp.nanosec))
    if not late or origin_ns == 0:
        return {}  # on sim time the stamps are no wall time
    ms = np.asarray(late) * 1e-6
    return {
        "median": round(float(np.median(ms)), 2),
        "p99": round(float(np.percentile(ms, 99)), 2),
        "max": round(float(ms.max()), 2),
    }


def run_variant(name: str, duration_s: float, push: bool, out: Path) -> dict[str, Any]:
    """One paced run of a variant on the body."""
    from ..robots import get_robot
    from ..tools.graph import (
        GraphRun,
        analyze_bag,
        analyze_body,
        run_graph,
        walk_origin_ns,
    )

    run = GraphRun(
        robot="nao",
        plant="mujoco",
        state_source="estimator",
        real_time_factor=1.0,
        duration_s=duration_s,
        push=get_robot("nao").demo_push if push else None,
        out_dir=out,
        timeout_s=duration_s * 4 + 60.0,
        **VARIANTS[name],
    )
    result = run_graph(run)
    bag = result["bag"]
    diagnostics = analyze_bag(bag, 1.0)["diagnostics"]
    body = analyze_body(bag)
    sim = diagnostics.get("ismpc_ros: nao_sim_node", {})
    estimator = diagnostics.get("ismpc_ros: state_estimator_node", {})
    bridge = diagnostics.get("ismpc_ros: nao_bridge_node", {})
    fell = sim.get("fell", "?")
    record: dict[str, Any] = {
        "variant": name,
        "walked": fell == "no",
        "fell": None if fell == "no" else fell,
        "fall_s": None,
        "mean_speed_mps": body.get("mean_speed_mps"),
        "com_error_mm": body.get("com_error_mm"),
        "chain_latency_ms": chain_latency_ms(bag, walk_origin_ns(bag)),
        # the body's own view: from its packet to the command answering it, and the
        # instants whose command came late or not at all
        "command_latency_ms": {
            k: sim.get(f"command_latency_ms_{k}") for k in ("median", "p99", "max")
        },
        "late_commands": sim.get("late_commands"),
        "missed_commands": sim.get("missed_commands"),
        "bridged_cycles": estimator.get("bridged_cycles"),
        "extrapolated_commands": bridge.get("extrapolated_commands"),
    }
    if fell != "no":
        log = Path(result["logs"]) / "nao_sim_node.log"
        for line in log.read_text().splitlines() if log.exists() else ():
            if "fell (" in line and "t = " in line:
                record["fall_s"] = float(line.split("t = ", 1)[1].split(" s", 1)[0])
                break
    return record


def main(argv: list[str] | None = None) -> int:
    """Print the records and the summary as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--push", action="store_true", help="NAO's demo push (frontal)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = parser.parse_args(argv)
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            for name in args.variants:
                record = run_variant(name, args.duration_s, args.push, Path(tmp) / f"{name}{i}")
                records.append(record)
                print(json.dumps(record), flush=True)
    summary = {}
    for name in args.variants:
        mine = [r for r in records if r["variant"] == name]
        falls = [r["fall_s"] for r in mine if r["fall_s"] is not None]
        summary[name] = {
            "walked": f"{sum(r['walked'] for r in mine)}/{len(mine)}",
            "fall_s": falls,
            "mean_speed_mps_median": float(
                np.median([r["mean_speed_mps"] for r in mine if r["mean_speed_mps"] is not None])
            )
            if any(r["mean_speed_mps"] is not None for r in mine)
            else None,
        }
    print(json.dumps({"duration_s": args.duration_s, "push": args.push, "summary": summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
