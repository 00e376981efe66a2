"""Are the plans executable? Each study variant and Panda scenario: solved, replayed, retimed.

For every variant: the plan's T, T_toppra (the time-optimal timing of its path under the
variant's actuator limits; a study variant without limits is retimed under the limits
of its scenario's test1-limits variant, the limits we documented for that arm), the
feed-forward + PD tracking error at 1 kHz and the open loop's first-second deviation.

    .venv/bin/python -m bench.executable
"""

from __future__ import annotations

import time

import numpy as np

from viapoint.env import Problem
from viapoint.env.motion.retime import executable, retime_plan
from viapoint.env.motion.simulate import simulate
from viapoint.optimizers.registry import minimize

CASES = [(s, v, "bfgs") for s in ("paper-two-link", "paper-elbow") for v in ("test1", "test2", "test3")]
CASES += [(s, "test1-limits", "cmaes") for s in ("paper-two-link", "paper-elbow")]
CASES += [(s, v, "cmaes") for s in ("panda-shelf", "panda-table") for v in ("avoid", "balanced")]


def row(scenario: str, variant: str, optimizer: str) -> str:
    with Problem(scenario, variant=variant) as problem:
        x = minimize(problem, optimizer, seed=0).x
        report = problem.report(x)
        feasible = problem.judge(report, problem.evaluate(x)).feasible
        limits = problem.actuator_limits
        source = "its own"
        if limits["velocity"] is None and limits["torque"] is None and "test1-limits" in problem.scenario.variants:
            with Problem(scenario, variant="test1-limits") as limited:
                limits, source = limited.actuator_limits, "test1-limits'"
        retiming = retime_plan(problem, x, limits)
        runnable = executable(problem, retiming, limits)
        replayed = simulate(problem, x).summary()
    duration = report.metrics["duration_s"]
    tracked, loose = replayed["feed_forward_and_pd"], replayed["open_loop"]
    return (f"| {scenario} | {variant} | {optimizer} | {'yes' if feasible else 'no'} | {duration:.2f} | "
            f"{retiming.duration_s:.2f} ({source}) | {duration / retiming.duration_s:.2f} | "
            f"{'-' if runnable is retiming else f'{runnable.duration_s:.2f}'} | "
            f"{max(tracked['max_error_rad']):.1e} | {max(loose['max_error_first_1_s_rad']):.1e} | "
            f"{'none' if tracked['first_contact_s'] is None else tracked['first_contact_s']} |")


def main() -> None:
    started = time.perf_counter()
    print("| scenario | variant | optimiser | feasible | T (s) | T_toppra (s) (limits) | T / T_toppra | "
          "jerk-bounded retiming (s) | PD tracking, max (rad) | open loop, first second (rad) | contact |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for case in CASES:
        print(row(*case), flush=True)
    print(f"\n{time.perf_counter() - started:.0f} s, seed 0, default budgets; simulation at 1 kHz, PD at 5 Hz")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
