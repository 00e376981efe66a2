"""Energy at an equal duration: viapoint's default optimiser held to each peer's motion duration.

A benchmark run compares motions as each method times them: the peers' are as fast as the
limits allow, viapoint's balanced cost buys power with time. This holds viapoint's duration
at the peer's (``Problem.hold_duration``) on every instance the peer solved, and compares
the energy and f3 of the two motions, both judged by the same verdict.

    python -m bench.equal_duration docs/benchmark-mbm [--peers ompl:RRTConnect,drake:kto]

reads the run's ``runs.csv`` and writes ``equal_duration.csv`` and ``equal_duration.md`` beside it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from viapoint.experiments.suite import Instance, instances, load_suite
from viapoint.optimizers import DEFAULT_OPTIMIZER, minimize
from viapoint.optimizers.pool import spawned_pool

#: The budget of each held run (the benchmark's).
BUDGET = 4000


def held_run(instance: Instance, duration: float, budget: int) -> dict:
    """The default optimiser on one instance with its duration held at ``duration``: the plan's
    verdict (and what it breaks), energy and f3."""
    started = time.perf_counter()
    with instance.problem() as problem:
        problem.hold_duration(duration)
        start = problem.layout.retimed(problem.initial_x, duration)  # the initial trajectory, run in that time
        result = minimize(problem, DEFAULT_OPTIMIZER, x0=start, budget=budget, seed=0)
        report = problem.report(result.x)
        verdict = problem.judge(report)
        return {"held_feasible": verdict.feasible, "held_violations": " ".join(verdict.violations),
                "held_energy_J": report.metrics["energy_J"],
                "held_f3": report.metrics["power_sq_integral"], "held_wall_time_s": time.perf_counter() - started}


def compare(folder: Path, suite: str, peers: list[str], workers: int, budget: int = BUDGET) -> pd.DataFrame:
    runs = pd.read_csv(folder / "runs.csv")
    solved = runs[runs.optimizer.isin(peers) & runs.feasible].copy()
    by_name = {instance.name: instance for instance in instances(load_suite(suite))}  # drawn once
    with spawned_pool(workers) as pool:
        futures = [pool.submit(held_run, by_name[row.instance], float(row.duration_s), budget)
                   for row in solved.itertuples()]
        held = [future.result() for future in futures]
    return pd.concat([solved[["instance", "family", "optimizer", "duration_s", "energy_J", "power_sq_integral"]]
                      .reset_index(drop=True), pd.DataFrame(held)], axis=1)


def summary(table: pd.DataFrame) -> str:
    lines = [f"{DEFAULT_OPTIMIZER} held to each peer's duration on the instances the peer solved "
             f"(budget {BUDGET}); ratios are {DEFAULT_OPTIMIZER}'s over the peer's, medians over the "
             "instances both plans are feasible on.", "",
             "| family | peer | peer feasible | held feasible | energy ratio | f3 ratio | less energy |",
             "|---|---|---|---|---|---|---|"]
    for (family, peer), group in table.groupby(["family", "optimizer"]):
        both = group[group.held_feasible]
        energy = both.held_energy_J / both.energy_J
        f3 = both.held_f3 / both.power_sq_integral
        lines.append(f"| {family} | {peer} | {len(group)} | {len(both)} | "
                     f"{np.median(energy) if len(both) else float('nan'):.2f} | "
                     f"{np.median(f3) if len(both) else float('nan'):.2f} | {int((energy < 1).sum())}/{len(both)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a benchmark run's folder (its runs.csv)")
    parser.add_argument("--suite", default="mbm")
    parser.add_argument("--peers", default="ompl:RRTConnect,drake:kto")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    table = compare(args.folder, args.suite, args.peers.split(","), args.workers)
    table.to_csv(args.folder / "equal_duration.csv", index=False)
    text = summary(table)
    (args.folder / "equal_duration.md").write_text("# Energy at an equal duration\n\n" + text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
