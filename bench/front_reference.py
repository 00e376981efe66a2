"""An independent reference for the epsilon-constraint fronts: a slow multi-start at each duration.

At every duration of the front config's grid, with T held: CMA-ES from the initial
trajectory with three seeds and a large budget, BFGS from random points of the box,
and (two via points) BFGS from the one-via-point reference embedded. The best
feasible f3 on the dense grid is the reference the fronts are held against.

    .venv/bin/python -m bench.front_reference [OUT.json [RESULTS_DIR]]

writes the reference to OUT.json (unless it exists and RESULTS_DIR is given) and
compares the fronts of the sweep in RESULTS_DIR (e.g. results/pareto) with it.
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from viapoint.env import Problem, load_scenario
from viapoint.experiments.config import load_config
from viapoint.optimizers.front import duration_grid, embedded
from viapoint.optimizers.registry import minimize

CONFIG = Path(__file__).resolve().parents[1] / "experiments" / "pareto.yaml"
RANDOM_STARTS = 6
CMAES_SEEDS = 3
CMAES_BUDGET = 20_000


def _best(problem: Problem, designs: list[np.ndarray]) -> tuple[float, np.ndarray | None]:
    best, chosen = np.inf, None
    for x in designs:
        report = problem.report(x)
        if problem.judge(report, problem.evaluate(x)).feasible and report.metrics["power_sq_integral"] < best:
            best, chosen = report.metrics["power_sq_integral"], x
    return best, chosen


def reference(scenario: str, weights: dict, via_points: int, samples: int | None, durations: list[float]) -> list:
    problem = Problem(scenario, weights=weights, via_points=via_points, samples=samples)
    lower = Problem(scenario, weights=weights, via_points=via_points - 1, samples=samples) if via_points > 1 else None
    rng, out = np.random.default_rng(0), []
    try:
        lower_designs = reference_designs(lower, durations, rng) if lower is not None else [None] * len(durations)
        for duration, seed_design in zip(durations, lower_designs, strict=True):
            out.append(_point(problem, duration, rng, None if seed_design is None else
                              embedded(lower, seed_design, problem, duration)))
    finally:
        problem.close()
        if lower is not None:
            lower.close()
    return out


def reference_designs(problem: Problem, durations: list[float], rng) -> list[np.ndarray | None]:
    return [_point(problem, t, rng, None)["design"] for t in durations]


def _point(problem: Problem, duration: float, rng, seed_design) -> dict:
    problem.hold_duration(duration)
    x0 = problem.layout.retimed(problem.initial_x, duration)
    designs = [minimize(problem, "cmaes", x0=x0, seed=s, budget=CMAES_BUDGET, options={"workers": 1}).x
               for s in range(CMAES_SEEDS)]
    for _ in range(RANDOM_STARTS):
        start = problem.design(problem.layout.decode(rng.uniform(-1, 1, problem.layout.size)))
        designs.append(minimize(problem, "bfgs", x0=start).x)
    if seed_design is not None:
        designs.append(minimize(problem, "bfgs", x0=seed_design).x)
    f3, design = _best(problem, designs)
    return {"duration_s": duration, "f3": f3, "design": design}


def compare(reference_document: dict, results_dir: Path) -> list[str]:
    """Each front of a sweep against the best f3 known at each duration (the reference's or
    any front's, whichever is lower): median and largest excess."""
    fronts = [json.loads(line) for line in (results_dir / "results.jsonl").read_text().splitlines()]
    fronts = [r for r in fronts if r.get("kind") == "front"]
    best: dict = {}
    for key, points in reference_document.items():
        if key != "wall_s":
            for p in points:
                best[key, round(p["duration_s"], 9)] = p["f3"]
    for r in fronts:
        for p in r["points"]:
            if p["feasible"]:
                slot = (f"{r['scenario']}/{r['variant']}", round(p["duration_s"], 9))
                best[slot] = min(best.get(slot, np.inf), p["metrics"]["power_sq_integral"])
    lines = ["| front | optimiser | points | median above best | largest above best |", "|---|---|---|---|---|"]
    for r in fronts:
        key = f"{r['scenario']}/{r['variant']}"
        excess = [p["metrics"]["power_sq_integral"] / best[key, round(p["duration_s"], 9)] - 1
                  if p["feasible"] else np.inf for p in r["points"]]
        lines.append(f"| {key} | {r['optimizer']['name']} | {len(excess)} | {np.median(excess):.2%} | "
                     f"{max(excess):.2%} |")
    return lines


def main(out: str = "bench/front-reference.json", results_dir: str | None = None) -> None:
    if results_dir is not None and Path(out).is_file():  # compare a sweep with a reference made before
        print("\n".join(compare(json.loads(Path(out).read_text()), Path(results_dir))))
        return
    config = load_config(CONFIG)
    tasks = []
    for scenario in config.scenarios:
        for variant in config.variants:
            if variant.front is None:
                continue
            durations = duration_grid(load_scenario(scenario), variant.front.points, variant.front.longest)
            tasks.append((scenario, variant.name, dict(variant.weights or {}), variant.via_points or 1,
                          config.samples, durations))
    started = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        futures = [pool.submit(reference, s, w, m, n, d) for s, _, w, m, n, d in tasks]
        document = {f"{s}/{v}": [{k: p[k] for k in ("duration_s", "f3")} for p in f.result()]
                    for (s, v, *_), f in zip(tasks, futures, strict=True)}
    document["wall_s"] = time.perf_counter() - started
    Path(out).write_text(json.dumps(document, indent=1))
    print(f"reference of {len(tasks)} fronts in {document['wall_s']:.0f} s: {out}")
    if results_dir is not None:
        print("\n".join(compare(document, Path(results_dir))))


if __name__ == "__main__":
    main(*sys.argv[1:])
