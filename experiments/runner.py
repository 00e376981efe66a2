"""Run a sweep on a local process pool, resumably, and write its tables.

Each finished job's result JSON is written to ``DIR/jobs/<key>.json`` at once
(atomically), so an interrupted sweep started again skips what is done.  A DH robot's
generated URDF is kept once, as ``DIR/robots/<robot>-<SHA-256 prefix>.urdf``: the file its
results' ``provenance`` names by hash.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

from viapoint.experiments.config import Job, SweepConfig
from viapoint.experiments.optimal_control import BoundRequest, attach_optimal_control, solve_bounds
from viapoint.optimizers import SolveRequest, solve
from viapoint.optimizers.front import FrontRequest, solve_front
from viapoint.optimizers.pool import spawned_pool

__all__ = ["SCALAR_METRICS", "load_results", "result_path", "run_jobs", "run_sweep", "write_json", "write_tables"]

SCALAR_METRICS = (
    "duration_s", "energy_J", "mean_power_W", "power_sq_integral", "peak_power_W",
    "clearance_m", "collision", "ee_error_m", "joint_limit_violation_rad",
    "potential_energy_change_J", "f3_lower_bound", "f3_over_bound",
    "time_optimal_duration_s", "duration_over_time_optimal",
)
#: A front point's metrics beyond a solve's: the optimal-control optimum beside it.
FRONT_METRICS = ("f3_optimal_control", "f3_over_optimal")


def result_path(out_dir: Path, job: Job) -> Path:
    return out_dir / "jobs" / f"{job.key}.json"


def write_json(path: Path, document: dict) -> None:
    _write_atomically(path, json.dumps(document))


def _write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    temporary.write_text(text)
    os.replace(temporary, path)


def _keep_generated_urdf(out_dir: Path, result: dict) -> Path | None:
    """Write the URDF a DH robot's result was computed with beside the sweep's results, once
    (the path; None for a robot loaded from a file)."""
    robot = (result.get("provenance") or {}).get("robot") or {}
    if not robot.get("generated_from_dh"):
        return None
    path = out_dir / "robots" / f"{robot['name']}-{robot['urdf_sha256'][:16]}.urdf"
    if not path.is_file():
        scenario = SolveRequest.model_construct(scenario=result["request"]["scenario"]).load_scenario()
        _write_atomically(path, scenario.robot_spec().urdf()[0])
    return path


def _run_job(kind: str, request: dict) -> dict:
    if kind == "bound":
        return solve_bounds(BoundRequest.model_validate(request))
    if kind == "front":
        return solve_front(FrontRequest.model_validate(request))
    return solve(SolveRequest.model_validate(request))


def _outcome(result: dict) -> str:
    """A job's result in a few characters: a solve's cost, a front's lowest (its shortest
    duration's is the highest), a bound's range."""
    if result.get("kind") == "bound":
        values = [p["f3_optimal_control"] for p in result["points"]]
        return f"f3 >= {min(values):.4g}..{max(values):.4g}"
    if result.get("kind") == "front":
        return f"f={min((p['objective'] for p in result['points']), default=float('nan')):.4g}"
    return f"f={result['objective']:.4g}"


class _Progress:
    """Job count and each job's outcome on one terminal line; a line per job otherwise.  No
    running best: the jobs' problems differ, and a least cost across them means nothing."""

    def __init__(self, total: int, done: int, stream=sys.stderr) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.tty = stream.isatty()

    def update(self, job: Job, result: dict | None, seconds: float) -> None:
        self.done += 1
        status = "FAILED" if result is None else _outcome(result)
        seconds = seconds if result is None else result["wall_time_s"]
        line = f"[{self.done:4d}/{self.total}] {job.title}: {status} ({seconds:.1f} s)"
        self.stream.write(("\r" + line.ljust(110)) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def run_sweep(
    config: SweepConfig,
    out_dir: str | Path,
    workers: int | None = None,
    on_result: Callable[[Job, dict], None] | None = None,
) -> tuple[list[dict], list[tuple[Job, str]]]:
    """Run every job of ``config`` not yet in ``out_dir``; returns (results, failures).

    Results are in job order and include those found from an earlier run.
    """
    return run_jobs(config.jobs(), out_dir, workers, on_result)


def run_jobs(
    jobs: list[Job],
    out_dir: str | Path,
    workers: int | None = None,
    on_result: Callable[[Job, dict], None] | None = None,
) -> tuple[list[dict], list[tuple[Job, str]]]:
    """``run_sweep`` for a list of jobs (a sweep's, or a benchmark's)."""
    out_dir = Path(out_dir)
    pending = [job for job in jobs if not result_path(out_dir, job).is_file()]
    workers = max(1, min(workers or os.cpu_count() or 1, len(pending) or 1))
    progress = _Progress(len(jobs), len(jobs) - len(pending))
    failures: list[tuple[Job, str]] = []

    def finish(job: Job, result: dict | None, error: str, seconds: float) -> None:
        if result is None:
            failures.append((job, error))
        else:
            write_json(result_path(out_dir, job), result)
            _keep_generated_urdf(out_dir, result)
            if on_result is not None:
                on_result(job, result)
        progress.update(job, result, seconds)

    if workers == 1:
        for job in pending:
            started = time.perf_counter()
            try:
                finish(job, _run_job(job.kind, job.request.model_dump()), "", time.perf_counter() - started)
            except Exception as error:  # one bad job must not end the sweep
                finish(job, None, f"{type(error).__name__}: {error}", time.perf_counter() - started)
    else:
        _run_pool(pending, workers, finish)
    progress.close()
    return load_results(out_dir, jobs), failures


def _run_pool(pending: list[Job], workers: int, finish) -> None:
    with spawned_pool(workers) as pool:
        started = {}
        futures = {}
        for job in pending:
            future = pool.submit(_run_job, job.kind, job.request.model_dump())
            futures[future] = job
            started[future] = time.perf_counter()
        remaining = set(futures)
        while remaining:
            done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for future in done:
                job, seconds = futures[future], time.perf_counter() - started[future]
                try:
                    finish(job, future.result(), "", seconds)
                except Exception as error:
                    finish(job, None, f"{type(error).__name__}: {error}", seconds)


def load_results(out_dir: Path, jobs: Iterable[Job]) -> list[dict]:
    results = []
    for job in jobs:
        path = result_path(out_dir, job)
        if path.is_file():
            results.append(json.loads(path.read_text()) | {"job": job.key})
    return attach_optimal_control(results)


def _row(result: dict) -> dict:
    row = {
        "job": result.get("job", ""),
        "scenario": result["scenario"],
        "variant": result["variant"],
        "optimizer": result["optimizer"]["name"],
        "seed": result["seed"],
        "status": result["status"],
        "feasible": result["feasible"],
        "violations": " ".join(result["violations"]),
        "objective": result["objective"],
        "initial_objective": result["initial_objective"],
        "dense_objective": result["metrics"]["dense_objective"],
        "evaluations": result["evaluations"],
        "wall_time_s": result["wall_time_s"],
        "via_points": result.get("via_points"),
    }
    for prefix, metrics in (("", result["metrics"]), ("initial_", result["initial_metrics"])):
        for name in SCALAR_METRICS:
            row[prefix + name] = metrics.get(name)  # results of older versions lack newer metrics
        if not prefix:
            for group in ("criteria", "scaled"):
                for criterion, value in metrics[group].items():
                    row[f"{group}_{criterion}"] = value
            row["peak_torque_Nm"] = json.dumps(metrics["peak_torque_Nm"])
    for criterion, value in result.get("weights", {}).items():
        row[f"weight_{criterion}"] = value
    return row


def _front_rows(result: dict) -> list[dict]:
    rows = []
    for index, point in enumerate(result["points"]):
        row = {"job": result.get("job", ""), "scenario": result["scenario"], "variant": result["variant"],
               "optimizer": result["optimizer"]["name"], "seed": result["seed"], "via_points": result["via_points"],
               "duration_s": point["duration_s"], "feasible": point["feasible"],
               "non_dominated": index in result["front"], "violations": " ".join(point["violations"]),
               "objective": point["objective"], "dense_objective": point["metrics"]["dense_objective"]}
        rows.append(row | {name: point["metrics"].get(name) for name in (*SCALAR_METRICS, *FRONT_METRICS)})
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def write_tables(results: list[dict], out_dir: str | Path) -> tuple[Path, Path]:
    """``results.csv`` (a row per solve, metrics as columns), ``fronts.csv`` (a row per point of
    each epsilon-constraint front, when there are any) and ``results.jsonl`` (every document)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, jsonl_path = out_dir / "results.csv", out_dir / "results.jsonl"
    _write_csv(csv_path, [_row(r) for r in results if r.get("kind", "solve") == "solve"])
    fronts = [row for r in results if r.get("kind") == "front" for row in _front_rows(r)]
    if fronts:
        _write_csv(out_dir / "fronts.csv", fronts)
    with jsonl_path.open("w") as handle:
        for result in results:
            handle.write(json.dumps(result) + "\n")
    return csv_path, jsonl_path
