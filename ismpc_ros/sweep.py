"""Push sweeps: the interval of forces a controller withstands along one axis.

A push of force F along the axis, applied at `push_time_s` for `push_duration_s`, is withstood
when the run, lasting at least 5 s after the push, does not fail. The interval [F_min, F_max]
around 0 is found by bisection to 1 N on each side; the two sides are bisected in parallel, one
process per core, with a progress bar on stderr.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

from .controllers import run_controller, with_footprint
from .core.simulation import Push
from .robots import load_robot

RECOVERY_TIME_S = 5.0
SEARCH_LIMIT_N = 1000.0
RESOLUTION_N = 1.0


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: robot, controller, axis, push timing, footprint."""

    robot: str
    controller: str
    axis: str  # "x" or "y"
    push_time_s: float = 2.7
    push_duration_s: float = 0.1
    footprint_m: float | None = None
    overrides: tuple[tuple[str, object], ...] = ()
    require_recovery: bool = False  # also ask the walk to be back to its commanded velocity


def withstands(spec: SweepSpec, force_n: float) -> bool:
    """True when the controller survives the push of `force_n` along the axis."""
    config = with_footprint(load_robot(spec.robot, dict(spec.overrides)), spec.footprint_m)
    force = (force_n, 0.0) if spec.axis == "x" else (0.0, force_n)
    duration = spec.push_time_s + spec.push_duration_s + RECOVERY_TIME_S
    result = run_controller(spec.controller, config, duration,
                            push=Push(force, spec.push_time_s, spec.push_duration_s))
    if result.fell:
        return False
    return not spec.require_recovery or recovered(result.ticks, config.walk_velocity_mps)


#: the walk has recovered when its CoM velocity over the last second is this close to the
#: commanded one, on each axis [m/s]
RECOVERY_TOLERANCE_MPS = 0.05


def recovered(ticks: list[dict[str, Any]], velocity_mps: tuple[float, float],
              window_s: float = 1.0) -> bool:
    """True when the mean CoM velocity of the last window_s is the commanded one (+-5 cm/s)."""
    end = ticks[-1]
    start = next(t for t in ticks if t["t"] >= end["t"] - window_s)
    span = end["t"] - start["t"]
    if span <= 0.0:
        return False
    return all(abs((end["com"][i] - start["com"][i]) / span - velocity_mps[i])
               <= RECOVERY_TOLERANCE_MPS for i in range(2))


def _job(args: tuple[SweepSpec, float]) -> bool:
    return withstands(*args)


def _progress(done: int, total: int, started: float, label: str) -> None:
    width = 30
    filled = int(width * done / max(total, 1))
    elapsed = time.perf_counter() - started
    sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
                     f"runs, {elapsed:5.1f} s")
    sys.stderr.flush()


def sweep(spec: SweepSpec, workers: int = 2, progress: bool = True) -> dict[str, Any]:
    """Bisect both sides of the withstood interval; returns the interval and its evidence."""
    started = time.perf_counter()
    # each side: lo withstood, hi not withstood (magnitudes)
    sides = {-1: [0.0, SEARCH_LIMIT_N], 1: [0.0, SEARCH_LIMIT_N]}
    runs: list[dict[str, Any]] = []
    rounds = 1
    while (SEARCH_LIMIT_N / 2**rounds) > RESOLUTION_N:
        rounds += 1
    total = 2 * (rounds + 1)
    label = f"{spec.robot} {spec.controller} {spec.axis}"
    with ProcessPoolExecutor(max_workers=workers) as pool:
        # first check the search limits themselves
        limits = list(pool.map(_job, [(spec, -SEARCH_LIMIT_N), (spec, SEARCH_LIMIT_N)]))
        for sign, ok in zip((-1, 1), limits):
            runs.append({"force_n": sign * SEARCH_LIMIT_N, "withstood": ok})
            if ok:
                sides[sign] = [SEARCH_LIMIT_N, SEARCH_LIMIT_N]
        done = 2
        if progress:
            _progress(done, total, started, label)
        while any(hi - lo > RESOLUTION_N for lo, hi in sides.values()):
            active = [s for s, (lo, hi) in sides.items() if hi - lo > RESOLUTION_N]
            mids = {s: 0.5 * (sides[s][0] + sides[s][1]) for s in active}
            outcomes = list(pool.map(_job, [(spec, s * mids[s]) for s in active]))
            for s, ok in zip(active, outcomes):
                runs.append({"force_n": s * mids[s], "withstood": ok})
                if ok:
                    sides[s][0] = mids[s]
                else:
                    sides[s][1] = mids[s]
            done += len(active)
            if progress:
                _progress(min(done, total), total, started, label)
    if progress:
        sys.stderr.write("\n")
    return {
        "spec": asdict(spec),
        "interval_n": [-sides[-1][0], sides[1][0]],
        "resolution_n": RESOLUTION_N,
        "search_limit_n": SEARCH_LIMIT_N,
        "runs": runs,
        "wall_time_s": time.perf_counter() - started,
    }


#: the paper's push ranges [N]: (section, controller, axis) -> (min, max)
PAPER_RANGES: dict[tuple[str, str, str], tuple[float, float]] = {
    ("V-A", "ismpc-sta", "x"): (-260.0, 304.2),
    ("V-A", "ismpc-sta", "y"): (-273.0, 124.8),
    ("V-A", "ismpc", "x"): (-136.5, 144.2),
    ("V-A", "ismpc", "y"): (-93.6, 97.5),
    ("V-B", "ismpc-sta", "x"): (-288.6, 290.0),
    ("V-B", "ismpc-sta", "y"): (-46.8, 245.7),
    ("V-B", "dcm-sta", "x"): (-265.2, 265.2),
    ("V-B", "dcm-sta", "y"): (-31.2, 222.3),
}

#: what each section of the paper sweeps: robot, controllers, push time, footprint
SECTIONS: dict[str, dict[str, Any]] = {
    "V-A": {"robot": "hrp4", "controllers": ("ismpc-sta", "ismpc"), "push_time_s": 2.7,
            "footprint_m": None},
    # d_z = 0.01 m mimics point feet for IS-MPC; the DCM method has point feet anyway. The push
    # comes at the start of a single support of IS-MPC with the left foot swinging.
    "V-B": {"robot": "hrp4", "controllers": ("ismpc-sta", "dcm-sta"), "push_time_s": 3.2,
            "footprint_m": 0.01},
}


def reproduce(section: str, overrides: dict[str, object] | None = None,
              workers: int = 2, push_time_s: float | None = None,
              require_recovery: bool = False) -> dict[str, Any]:
    """Sweep every controller and axis of a section of the paper; rows beside the paper's."""
    setup = dict(SECTIONS[section])
    if push_time_s is not None:
        setup["push_time_s"] = push_time_s
    rows = []
    for controller in setup["controllers"]:
        for axis in ("x", "y"):
            spec = SweepSpec(setup["robot"], controller, axis, setup["push_time_s"], 0.1,
                             setup["footprint_m"], tuple(sorted((overrides or {}).items())),
                             require_recovery)
            result = sweep(spec, workers=workers)
            paper = PAPER_RANGES.get((section, controller, axis))
            rows.append({"controller": controller, "axis": axis,
                         "interval_n": result["interval_n"], "paper_n": paper,
                         "runs": len(result["runs"]), "wall_time_s": result["wall_time_s"]})
    return {"section": section, "overrides": dict(overrides or {}), "rows": rows,
            "push_time_s": setup["push_time_s"], "footprint_m": setup["footprint_m"],
            "require_recovery": require_recovery,
            "ratios": _ratios(rows, setup["controllers"])}


def _ratios(rows: list[dict[str, Any]], controllers: tuple[str, ...]) -> dict[str, Any]:
    """Width of each controller's interval over the last controller's (the baseline)."""
    base = controllers[-1]
    width = {(r["controller"], r["axis"]): r["interval_n"][1] - r["interval_n"][0] for r in rows}
    paper = {(r["controller"], r["axis"]): (r["paper_n"][1] - r["paper_n"][0])
             if r["paper_n"] else None for r in rows}
    out: dict[str, Any] = {}
    for controller in controllers[:-1]:
        for axis in ("x", "y"):
            ours = width[(controller, axis)] / width[(base, axis)]
            theirs = (paper[(controller, axis)] / paper[(base, axis)]
                      if paper[(controller, axis)] and paper[(base, axis)] else None)
            out[f"{controller}/{base} {axis}"] = {"ours": ours, "paper": theirs}
    return out


def format_reproduction(report: dict[str, Any]) -> str:
    """The comparison table of a reproduction."""
    lines = [f"Sect. {report['section']} push ranges (bisection to 1 N), push at "
             f"{report['push_time_s']:g} s for 0.1 s"
             + (f", d_z = {report['footprint_m']:g} m" if report["footprint_m"] else "")
             + (", withstood = no failure and back to the commanded velocity"
                if report.get("require_recovery") else "")
             + (f", overrides {report['overrides']}" if report["overrides"] else ""),
             f"  {'controller':<12}{'axis':<6}{'ours [N]':>22}{'paper [N]':>22}"
             f"{'min diff':>10}{'max diff':>10}"]
    for row in report["rows"]:
        lo, hi = row["interval_n"]
        paper = row["paper_n"]
        if paper:
            dlo = 100.0 * (lo - paper[0]) / abs(paper[0])
            dhi = 100.0 * (hi - paper[1]) / abs(paper[1])
            ptxt, dtxt = f"[{paper[0]:.1f}, {paper[1]:.1f}]", f"{-dlo:+9.1f}%{dhi:+9.1f}%"
        else:
            ptxt, dtxt = "-", ""
        lines.append(f"  {row['controller']:<12}{row['axis']:<6}{f'[{lo:.1f}, {hi:.1f}]':>22}"
                     f"{ptxt:>22} {dtxt}")
    for name, ratio in report["ratios"].items():
        theirs = f"{ratio['paper']:.2f}" if ratio["paper"] else "-"
        lines.append(f"  range ratio {name}: ours {ratio['ours']:.2f}, paper {theirs}")
    lines.append("  (diff: how much wider (+) or narrower (-) our bound is than the paper's)")
    return "\n".join(lines)
