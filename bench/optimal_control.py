"""How far the study's spline family is from the best any smooth motion does (issue 32).

At every duration of the epsilon-constraint fronts (``experiments/pareto.yaml``), for both
study arms: the optimal-control optimum of f3 (``viapoint bound``'s collocation), the fronts'
best feasible f3 with one and two via points (from a sweep's ``fronts.csv``), and BFGS's f3
with 1 to ``MOST_VIA_POINTS`` via points, each count warm-started from the one below it
embedded (``front.embedded``) and from the initial plan, the better kept.

    .venv/bin/python -m bench.optimal_control [RESULTS_DIR [OUT_STEM]]

reads RESULTS_DIR/fronts.csv (default docs/pareto) and writes OUT_STEM.json and OUT_STEM.md
(default docs/pareto/optimal-control).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

from viapoint.env import Problem
from viapoint.optimizers.front import embedded
from viapoint.optimizers.peers.collocation import CollocationOptions, PowerBoundSolver
from viapoint.optimizers.registry import minimize

ROOT = Path(__file__).resolve().parents[1]
#: The fronts' weights: power, on the goal, the obstacle barrier only keeping plans clear.
WEIGHTS = {"obstacle": 0.001, "time": 0.0, "power": 1.0, "position": 1.0}
MOST_VIA_POINTS = 6
#: Collocation intervals per arm: the elbow's program is four times the two-link arm's.
INTERVALS = {"paper-two-link": 400, "paper-elbow": 200}


def front_best(rows: list[dict], scenario: str, via_points: int, duration: float) -> float | None:
    """The fronts' least feasible dense-grid f3 at ``duration`` with ``via_points``."""
    values = [float(r["power_sq_integral"]) for r in rows if r["scenario"] == scenario
              and int(r["via_points"]) == via_points and r["feasible"] == "True"
              and abs(float(r["duration_s"]) - duration) <= 1e-9 * duration]
    return min(values) if values else None


def spline_chain(scenario: str, duration: float) -> dict[int, float | None]:
    """BFGS's feasible dense-grid f3 at ``duration`` for 1 .. MOST_VIA_POINTS via points."""
    found, previous = {}, None
    for m in range(1, MOST_VIA_POINTS + 1):
        with Problem(scenario, variant="test2", weights=WEIGHTS, via_points=m) as problem:
            problem.hold_duration(duration)
            starts = [problem.layout.retimed(problem.initial_x, duration)]
            if previous is not None:
                with Problem(scenario, variant="test2", weights=WEIGHTS, via_points=m - 1) as lower:
                    starts.append(embedded(lower, previous, problem, duration))
            best = None
            for x0 in starts:
                x = minimize(problem, "bfgs", seed=0, x0=x0).x
                report = problem.report(x)
                if problem.judge(report, problem.evaluate(x)).feasible:
                    f3 = float(report.criteria["power"])
                    if best is None or f3 < best[0]:
                        best = (f3, x)
        found[m] = None if best is None else best[0]
        previous = None if best is None else best[1]
    return found


def measure(results: Path) -> dict:
    rows = list(csv.DictReader((results / "fronts.csv").open()))
    out = {"when": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "fronts": str(results), "arms": {}}
    for scenario in ("paper-two-link", "paper-elbow"):
        durations = sorted({float(r["duration_s"]) for r in rows if r["scenario"] == scenario})
        started = time.perf_counter()
        with Problem(scenario, variant="test2") as problem:
            solver = PowerBoundSolver(problem, CollocationOptions(intervals=INTERVALS[scenario], starts=4))
            points = []
            for duration in durations:
                bound = solver.solve(duration)
                chain = spline_chain(scenario, duration)
                points.append({**bound.as_dict(), "front_1via": front_best(rows, scenario, 1, duration),
                               "front_2via": front_best(rows, scenario, 2, duration),
                               "bfgs_by_via_points": chain})
                print(scenario, f"{duration:.3f}", f"{bound.f3:.5g}",
                      {m: None if v is None else round(v / bound.f3, 4) for m, v in chain.items()}, flush=True)
        out["arms"][scenario] = {"intervals": INTERVALS[scenario], "points": points,
                                 "wall_s": time.perf_counter() - started}
    return out


def ratio(value: float | None, optimum: float) -> str:
    return "–" if value is None else f"{value / optimum:.3f}"


def table(data: dict) -> str:
    lines = ["# The fronts against the optimal-control optimum", "",
             f"`python -m bench.optimal_control` on {data['when']}, fronts from `{data['fronts']}`. Per duration:",
             "the optimum of f3 (`viapoint bound`: collocation on N intervals, extrapolated from N/2 and N),",
             "then f3 / optimum for the fronts' best one- and two-via-point plans and for BFGS with 1 to "
             f"{MOST_VIA_POINTS} via points (each warm-started from the count below, embedded). – : no "
             "feasible plan.", ""]
    for scenario, arm in data["arms"].items():
        counts = list(arm["points"][0]["bfgs_by_via_points"])
        lines += [f"## {scenario} ({arm['intervals']} intervals, {arm['wall_s']:.0f} s)", "",
                  "| T (s) | optimum f3 | extrapolated by | front 1 via | front 2 via | "
                  + " | ".join(f"BFGS {m} via" for m in counts) + " |",
                  "|---" * (5 + len(counts)) + "|"]
        for p in arm["points"]:
            optimum = p["f3_optimal_control"]
            chain = p["bfgs_by_via_points"]
            lines.append(f"| {p['duration_s']:.2f} | {optimum:.5g} | {100 * p['discretisation_error']:.2f} % | "
                         f"{ratio(p['front_1via'], optimum)} | {ratio(p['front_2via'], optimum)} | "
                         + " | ".join(ratio(chain[m], optimum) for m in counts) + " |")
        lines.append("")
    lines += ["Ratios of 50 and more are BFGS runs that ended far from any good plan (feasible, since the study",
              "arms have no limits, but with f3 out of all proportion): a local method from two starts, kept as",
              "measured. The fronts are the sweep's (BFGS and CMA-ES, warm-started along the durations).", ""]
    return "\n".join(lines)


def main() -> int:
    results = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "pareto"
    stem = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "docs" / "pareto" / "optimal-control"
    data = measure(results)
    # json keys are strings: the via-point counts too
    stem.with_suffix(".json").write_text(json.dumps(data, indent=1, default=float))
    stem.with_suffix(".md").write_text(table(json.loads(stem.with_suffix(".json").read_text())))
    print(f"written: {stem.with_suffix('.json')}, {stem.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
