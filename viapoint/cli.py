"""The `viapoint` command line: a thin layer over env, optimizers, experiments and service."""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the commands import what they run, so that `viapoint --help` starts fast
    from viapoint.optimizers import SolveRequest
import yaml

__all__ = ["UsageError", "main"]


class UsageError(Exception):
    """Bad input from the command line: printed as one line, exit status 2."""


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from viapoint.env import Problem, list_scenarios, load_scenario

    for name in list_scenarios():
        scenario = load_scenario(name)
        line = f"{name:18s} robot={scenario.robot if isinstance(scenario.robot, str) else 'inline'}"
        line += f"  obstacles={len(scenario.obstacles)}  variants={','.join(scenario.variants) or '-'}"
        if args.initial:
            with Problem(scenario) as problem:
                m = problem.report(problem.initial_x).metrics
            line += (
                f"\n  initial: T={m['duration_s']:.2f} s  energy={m['energy_J']:.2f} J"
                f"  f3={m['power_sq_integral']:.2f} W²s  clearance={m['clearance_m']:.4f} m"
                f"  ee_error={m['ee_error_m']:.2e} m"
            )
        print(line)
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    from viapoint.env import CATALOGUE

    for name, robot in CATALOGUE.items():
        print(f"{name:16s} {robot.description}")
    return 0


def _parse_pairs(text: str | None, what: str) -> dict[str, Any]:
    """``a=1,b=2`` into a dict; numbers become numbers, true/false booleans."""
    out: dict[str, Any] = {}
    for item in filter(None, (text or "").split(",")):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{what}: expected name=value pairs separated by commas, got {item!r}")
        out[key.strip()] = yaml.safe_load(value.strip())
    return out


def progress_line(progress, budget: int | None) -> str:
    """One progress report in words: the stage (and its share of the budget) where it is not the main one."""
    total = f"/{budget}" if budget else ""
    line = f"  iteration {progress.iteration:5d}  evaluations {progress.evaluations:6d}{total}" \
           f"  best {progress.best_objective:.6g}"
    if progress.stage_best is not None:  # a preparatory stage (the main one reports the run's best)
        line += f"  [{progress.stage}: {progress.stage_share:.0%} of the budget, best {progress.stage_best:.6g}]"
    return line


class _ProgressLine:
    """A one-line progress display on a terminal; silent otherwise."""

    def __init__(self, budget: int | None, stream=sys.stderr) -> None:
        self.budget, self.stream = budget, stream
        self.enabled = stream.isatty()

    def __call__(self, progress) -> None:
        if self.enabled:
            self.stream.write("\r" + progress_line(progress, self.budget) + "   ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")


def _process_age() -> float | None:
    """Seconds since this process started (Linux's /proc; None elsewhere)."""
    try:
        with open("/proc/self/stat") as stat, open("/proc/uptime") as uptime:
            ticks = int(stat.read().rsplit(")", 1)[1].split()[19])
            return float(uptime.read().split()[0]) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _times_line(times: dict[str, float | None], total: float | None) -> str:
    """Where a solve's wall time went: "time: start-up 0.80 s (interpreter and imports), …"."""
    words = {"start-up": "interpreter and imports", "set-up": "the problem: IK, references, kernels",
             "optimisation": None, "result": "dense-grid report, verdict, T_toppra",
             "output": "files and figures asked for"}
    parts = [f"{name} {value:.2f} s" + (f" ({words[name]})" if words[name] else "")
             for name, value in times.items() if value is not None]
    end = "" if total is None else f"; {total:.2f} s since the process started"
    return "  time: " + ", ".join(parts) + end


def _summary(result: dict, setup_s: float) -> str:
    m, m0 = result["metrics"], result["initial_metrics"]

    def change(key: str) -> str:
        return f"{(m[key] / m0[key] - 1):+.1%}" if m0[key] else ""

    def clearance(metrics: dict) -> str:
        return "n/a" if metrics["clearance_m"] is None else f"{metrics['clearance_m']:.4f} m"

    rows = [
        (f"objective f (N = {result['samples_n']})", f"{result['initial_objective']:.6g}",
         f"{result['objective']:.6g}", ""),
        (f"  on the dense grid ({result['dense_samples_n']})", f"{m0['dense_objective']:.6g}",
         f"{m['dense_objective']:.6g}", ""),
        ("duration", f"{m0['duration_s']:.3f} s", f"{m['duration_s']:.3f} s", change("duration_s")),
        ("energy", f"{m0['energy_J']:.2f} J", f"{m['energy_J']:.2f} J", change("energy_J")),
        ("mean power", f"{m0['mean_power_W']:.2f} W", f"{m['mean_power_W']:.2f} W", change("mean_power_W")),
        ("f3 = ∫Σ(u·q̇)²", f"{m0['power_sq_integral']:.2f}", f"{m['power_sq_integral']:.2f}",
         change("power_sq_integral")),
        ("clearance", clearance(m0), clearance(m), ""),
        ("end-effector error", f"{m0['ee_error_m']:.2e} m", f"{m['ee_error_m']:.2e} m", ""),
    ]
    label = " ".join(filter(None, [result["scenario"], result["variant"]]))
    head = (f"{label} · {result['optimizer']['name']} · seed {result['seed']} · {result['evaluations']} evaluations;"
            f" optimisation took {result['wall_time_s']:.2f} s (set-up {setup_s:.2f} s) · {result['status']}")
    lines = [head, f"  {'':26s} {'initial':>14s} {'optimised':>14s} {'change':>8s}"]
    lines += [f"  {a:26s} {b:>14s} {c:>14s} {d:>8s}" for a, b, c, d in rows]
    lines.append(f"  ended: {result['message']}")
    lines.append(f"  verdict: {result['verdict']['summary']}")
    if not result["feasible"]:
        lines.append(f"  try: {_remedy(result)}")
    lines += [f"  warning: {warning}" for warning in result.get("warnings", [])]
    return "\n".join(lines)


#: What runs where no optimiser is named (``optimizers.DEFAULT_OPTIMIZER``: the CLI imports
#: no optimiser to print its help; a test holds the two equal).
DEFAULT_OPTIMIZER = "cmaes-bfgs"


def _remedy(result: dict) -> str:
    """What to try after an infeasible plan: the global method, or more budget and via points."""
    if result["optimizer"]["name"] != DEFAULT_OPTIMIZER:
        return (f"--optimizer {DEFAULT_OPTIMIZER} (a global search before the polish: a local method stays in "
                "the basin it starts in)")
    return (f"--budget {2 * result['evaluations']} or --via-points {result['via_points'] + 1} (more search, or a "
            "more flexible path)")


def _writable_file(flag: str, path: str | None, suffix: str | None = None) -> Path | None:
    """Check an output path before any work: its folder exists and, if given, the suffix."""
    if path is None:
        return None
    target = Path(path)
    if suffix and target.suffix.lower() != suffix:
        raise UsageError(f"{flag}: must end in {suffix}, got {path!r}")
    if not target.parent.is_dir():
        raise UsageError(f"{flag}: folder {str(target.parent)!r} does not exist")
    if target.is_dir():
        raise UsageError(f"{flag}: {path!r} is a folder")
    return target


def _cmd_solve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from viapoint.optimizers import SolveRequest, solve

    started = time.perf_counter()
    start_up = _process_age()
    out = _writable_file("--out", args.out)
    plot = _writable_file("--plot", args.plot, ".png")
    animation = _writable_file("--animate", args.animate, ".gif")
    try:
        request = SolveRequest(
            scenario=args.scenario,
            variant=args.variant,
            weights=_parse_pairs(args.weights, "--weights") or None,
            via_points=args.via_points,
            samples=args.samples,
            final=args.final,
            optimizer={"options": _parse_pairs(args.options, "--options")}
            | ({} if args.optimizer is None else {"name": args.optimizer}),
            seed=args.seed,
            budget=args.budget,
        )
    except ValidationError as error:
        first = error.errors()[0]
        flag = "--" + str(first["loc"][0]).replace("_", "-") if first["loc"] else "arguments"
        message = first["msg"].removeprefix("Value error, ")
        if flag == "--optimizer" and message.startswith("optimizer options: "):  # an option's, not the name's
            flag, message = "--options", message.removeprefix("optimizer options: ")
        raise UsageError(f"{flag}: {message}") from None
    problem = request.problem()
    setup = time.perf_counter() - started
    progress = _ProgressLine(request.budget)
    solving = time.perf_counter()
    try:
        result = solve(request, callback=progress, problem=problem)
    finally:
        progress.close()
    times = {"start-up": start_up, "set-up": setup, "optimisation": result["wall_time_s"],
             "result": time.perf_counter() - solving - result["wall_time_s"]}
    robot_file = None
    if out:
        out.write_text(json.dumps(result, indent=1))
        if result["provenance"]["robot"]["generated_from_dh"]:  # the URDF PyBullet loaded, kept beside
            robot_file = out.with_suffix(".urdf")
            robot_file.write_text(problem.robot.urdf()[0])
    if plot:
        from viapoint.env.motion.figures import save_figure, trajectory_figure

        x = np.asarray(result["design_vector"])
        save_figure(trajectory_figure(problem, x, " ".join(filter(None, [result["scenario"], result["variant"]]))),
                    plot)
    if animation:
        from viapoint.env.motion.animate import write_gif

        write_gif(problem, np.asarray(result["design_vector"]), animation)
    problem.close()
    times["output"] = time.perf_counter() - solving - times["optimisation"] - times["result"]
    print(_summary(result, setup))
    print(_times_line(times, _process_age()))
    for label, path in (("result", out), ("robot model", robot_file), ("figure", plot), ("animation", animation)):
        if path:
            print(f"  {label}: {path}")
    return 0


def _load_result(path: str):
    """The request and design vector of a result JSON, checked before any work."""
    from pydantic import ValidationError

    from viapoint.optimizers import SolveRequest

    source = Path(path)
    if not source.is_file():
        raise UsageError(f"RESULT: no such file {path!r}")
    try:
        document = json.loads(source.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UsageError(f"RESULT: {path!r} is not JSON ({error})") from None
    if not isinstance(document, dict) or document.get("kind") == "front" or "design_vector" not in document:
        raise UsageError(f"RESULT: {path!r} is not the result of one solve (viapoint solve --out)")
    try:
        request = SolveRequest.model_validate(document.get("request"))
    except ValidationError as error:
        raise UsageError(f"RESULT: its request is not valid: {error.errors()[0]['msg']}") from None
    x = np.asarray(document["design_vector"], dtype=float)
    return document, request, x


@contextlib.contextmanager
def _planned(request: SolveRequest, x: np.ndarray):
    """The result's problem, rebuilt from its request with the design checked against it; closed after."""
    problem = request.problem()
    try:
        problem.layout.validate(x)
        yield problem
    finally:
        problem.close()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from viapoint.env.motion.simulate import simulate

    document, request, x = _load_result(args.result)
    out = _writable_file("--out", args.out)
    figure = _writable_file("--figure", args.figure, ".png")
    if not 100 <= args.rate <= 20000:
        raise UsageError(f"--rate: must be between 100 and 20000 Hz, got {args.rate:g}")
    with _planned(request, x) as problem:
        simulation = simulate(problem, x, rate_hz=args.rate)
        joint_names = list(problem.scene.joint_names)
    summary = simulation.summary()
    if out:  # the summary, then both replays step by step
        trajectories = {"joint_names": joint_names, "feed_forward_and_pd": simulation.closed_loop.trajectory(),
                        "open_loop": simulation.open_loop.trajectory()}
        out.write_text(json.dumps({**summary, "trajectories": trajectories}, indent=1))
    if figure:
        from viapoint.env.motion.figures import save_figure

        save_figure(simulation.figure(f"{document['scenario']} {document.get('variant') or ''}: replayed at "
                                      f"{args.rate:g} Hz"), figure)
    print(_simulation_text(summary))
    for label, path in (("summary and replays", out), ("figure", figure)):
        if path:
            print(f"  {label}: {path}")
    return 0


def _cmd_retime(args: argparse.Namespace) -> int:
    from viapoint.env.motion.retime import executable, limit_use, retime_plan

    _, request, x = _load_result(args.result)
    out = _writable_file("--out", args.out)
    _check_export_rate(args.rate)
    acceleration = None
    if args.acceleration:
        try:
            acceleration = np.array([float(v) for v in args.acceleration.split(",")])
        except ValueError:
            raise UsageError(f"--acceleration: expected numbers separated by commas, got {args.acceleration!r}") \
                from None
    with _planned(request, x) as problem:
        if acceleration is not None and (acceleration.shape != (problem.dof,) or not np.all(acceleration > 0)
                                         or not np.all(np.isfinite(acceleration))):
            raise UsageError(f"--acceleration: needs {problem.dof} positive numbers (one per joint)")
        limits = problem.actuator_limits.replaced("acceleration", acceleration, "--acceleration")
        retiming = retime_plan(problem, x, limits)
        if retiming is None:
            raise UsageError("the plan's problem has no velocity, acceleration or torque limits: "
                             "any path can be run arbitrarily fast (give --acceleration)")
        use = limit_use(problem, retiming, limits)
        runnable = executable(problem, retiming, limits)
        runnable_use = limit_use(problem, runnable, limits) if runnable is not retiming else None
        if out:
            from viapoint.env.motion.export import export_trajectory

            exported = export_trajectory(problem, x, args.rate, "retimed", limits, runnable)
    duration = problem.layout.split(x)[2]
    summary = {"duration_s": duration, "time_optimal_duration_s": retiming.duration_s,
               "duration_over_time_optimal": duration / retiming.duration_s, "grid": retiming.grid,
               "durations_by_grid": retiming.durations, "converged": retiming.converged,
               "stretch_after_check": retiming.stretch, "limit_use": use, "limits": limits.as_dict(),
               "jerk_bounded": None if runnable_use is None else {
                   "duration_s": runnable.duration_s, "window_s": runnable.window_s,
                   "stretch_after_check": runnable.stretch, "limit_use": runnable_use}}
    if out:  # the summary, then the trajectory a controller runs at --rate (a ROS JointTrajectory, as export's)
        out.write_text(json.dumps({**summary, "trajectory": exported.joint_trajectory()}, indent=1))
    print(f"T = {duration:.3f} s, T_toppra = {retiming.duration_s:.3f} s, T / T_toppra = "
          f"{summary['duration_over_time_optimal']:.3f} (grid {retiming.grid}: "
          + " → ".join(f"{d:.4f}" for d in retiming.durations) + " s"
          + ("" if retiming.converged else ", not converged to 0.1 %: an upper bound") + ")")
    if retiming.stretch > 1.0:
        print(f"  toppra's {retiming.durations[-1]:.3f} s slowed {100 * (retiming.stretch - 1):.2g} % to keep "
              "every limit between its grid points (20,001 instants and its grid checked)")
    _print_use("time-optimal", use)
    if runnable_use is not None:
        print(f"  jerk-bounded: {runnable.duration_s:.3f} s (toppra's timing averaged over "
              f"{1e3 * runnable.window_s:.3g} ms, slowed {100 * (runnable.stretch - 1):.3g} %; "
              "toppra's own jerk and torque rate are unbounded)")
        _print_use("jerk-bounded", runnable_use)
    if out:
        print(f"  summary and {'jerk-bounded' if runnable_use else 'time-optimal'} trajectory: {out}")
    return 0


def _cmd_bound(args: argparse.Namespace) -> int:
    from viapoint.env import Problem
    from viapoint.optimizers.peers.collocation import CollocationOptions, PowerBoundSolver

    out = _writable_file("--out", args.out)
    try:
        durations = [float(v) for v in args.duration.split(",")]
    except ValueError:
        raise UsageError(f"--duration: expected seconds separated by commas, got {args.duration!r}") from None
    if not durations or len(durations) > 50 or not all(np.isfinite(d) and 0 < d <= 3600 for d in durations):
        raise UsageError("--duration: from 1 to 50 durations, each above 0 and at most 3600 s")
    try:
        options = CollocationOptions(intervals=args.intervals, starts=args.starts)
    except ValueError as error:  # "intervals: ..." is the flag's
        raise UsageError(f"--{error}") from None
    with Problem(args.scenario, variant=args.variant) as problem:
        solver = PowerBoundSolver(problem, options)
        bounds = [solver.solve(duration) for duration in durations]
    for bound in bounds:
        print(f"T = {bound.duration_s:.4g} s: f3 >= {bound.f3:.6g} W²s (optimal control: {bound.f3_fine:.6g} on "
              f"{bound.intervals} intervals, {bound.f3_coarse:.6g} on {bound.intervals // 2}, extrapolated by "
              f"{100 * bound.discretisation_error:.2g} %; "
              f"{bound.starts_converged} of {options.starts} starts solved; peak torques "
              + ", ".join(f"{v:.3g}" for v in bound.peak_torque) + " N·m)")
    if out:
        out.write_text(json.dumps({"scenario": problem.scenario.name, "variant": args.variant,
                                   "bounds": [bound.as_dict() for bound in bounds]}, indent=1))
        print(f"  bounds: {out}")
    return 0


def _print_use(timing: str, use: dict) -> None:
    for name, values in use.items():
        if values is not None:
            print(f"  {timing} {name}: " + ", ".join(f"{100 * v:.2f}" for v in values) + " % of the limits")


def _check_export_rate(rate: float) -> None:
    if not (np.isfinite(rate) and 1.0 <= rate <= 20000.0):
        raise UsageError(f"--rate: must be between 1 and 20000 Hz, got {rate:g}")


def _cmd_export(args: argparse.Namespace) -> int:
    from viapoint.env.motion.export import export_trajectory

    _, request, x = _load_result(args.result)
    _check_export_rate(args.rate)
    default = Path(args.result).with_name(f"{Path(args.result).stem}-{args.timing}-{args.rate:g}hz.{args.format}")
    out = _writable_file("--out", args.out or str(default), f".{args.format}")
    with _planned(request, x) as problem:
        try:
            exported = export_trajectory(problem, x, args.rate, args.timing)
        except ValueError as error:  # too many points, or nothing to retime under
            raise UsageError(str(error).replace("rate_hz:", "--rate:")) from None
    out.write_text(exported.csv() if args.format == "csv" else exported.json())
    print(f"{len(exported.t)} points at {args.rate:g} Hz over {exported.t[-1]:.3f} s ({args.timing} timing), "
          f"joints {', '.join(exported.joint_names)}")
    print(f"  trajectory: {out}")
    return 0


def _frames(value: int) -> int:
    if not 2 <= value <= 400:
        raise UsageError(f"--frames: must be between 2 and 400, got {value}")
    return value


def _cmd_animate(args: argparse.Namespace) -> int:
    from viapoint.env.motion.animate import write_gif

    _, request, x = _load_result(args.result)
    out = _writable_file("--out", args.out, ".gif")
    frames = _frames(args.frames)
    with _planned(request, x) as problem:
        data = write_gif(problem, x, out, frames)
    print(f"animation: {out} ({frames} frames, {len(data) / 1e3:.0f} kB)")
    return 0


def _simulation_text(summary: dict) -> str:
    lines = [f"replayed in PyBullet's forward dynamics at {summary['rate_hz']:g} Hz:"]
    for key, label in (("feed_forward_and_pd", "feed-forward + PD"), ("open_loop", "feed-forward only")):
        run = summary[key]
        contact = "none" if run["first_contact_s"] is None else f"at {run['first_contact_s']:.3f} s"
        limits = "" if run["torque_over_limit"] is None else (
            f", peak torque {max(run['torque_over_limit']):.0%} of its limit"
            + (f" (saturated {run['saturated_share']:.0%} of the time)" if run["saturated"] else ""))
        lines.append(f"  {label}: max joint error {max(run['max_error_rad']):.2e} rad "
                     f"(first second {max(run['max_error_first_1_s_rad']):.2e}), end-effector error at the end "
                     f"{run['ee_error_m']:.2e} m, contact {contact}{limits}")
    return "\n".join(lines)


def _cmd_view(args: argparse.Namespace) -> int:
    from viapoint.env.motion.view3d import scene_commands, standalone_html

    _, request, x = _load_result(args.result)
    out = _writable_file("--html", args.html, ".html")
    if args.seconds is not None and not 0 < args.seconds <= 86_400:
        raise UsageError(f"--for: must be between 0 and 86400 seconds, got {args.seconds}")
    with _planned(request, x) as problem:
        if out is not None:
            page = standalone_html(problem, x, f"viapoint: {Path(args.result).name}")
            out.write_text(page, encoding="utf-8")
            print(f"3-D view: {out} ({len(page) / 1e6:.1f} MB, one file: open it in a browser)")
            return 0
        scene = scene_commands(problem, x)
    from viapoint.viewer import served

    # a SIGTERM ends the block like Ctrl-C does, so that the server is stopped
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with served(scene) as visualizer:
        print(f"3-D view: {visualizer.url()}  (meshcat; the motion plays under Animations; Ctrl-C stops)", flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            time.sleep(args.seconds if args.seconds is not None else 86_400 * 365)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from viapoint.experiments.config import load_config
    from viapoint.experiments.report import write_report
    from viapoint.experiments.runner import run_sweep, write_tables

    config = load_config(args.config)
    out = Path(args.out or Path("results") / config.name)
    if args.service:
        from viapoint.service.client import run_remote_sweep

        results, failures = run_remote_sweep(args.service, config, out, api_key=args.api_key)
    else:
        results, failures = run_sweep(config, out, workers=args.workers)
    csv_path, jsonl_path = write_tables(results, out)
    command = "viapoint sweep " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["sweep"] else ""
    report = write_report(config, results, out, command=command)
    print(f"{len(results)} of {len(config.jobs())} jobs done; results: {csv_path}, {jsonl_path}")
    print(f"report: {report}")
    for job, error in failures:
        print(f"failed: {job.key}: {error}", file=sys.stderr)
    return 1 if failures else 0


def _check_references(suite, path: Path) -> int:
    """``benchmark --check-references``: each reference's plan evaluated again; 1 where one no
    longer costs its objective or passes the verdict."""
    from viapoint.experiments.references import check_references, load_references

    checks = check_references(suite, load_references(path))
    for check in checks:
        if check.status != "reproduced":
            print(f"{check.status:12s} {check.instance}: {check.objective:.10g} on file, {check.today:.10g} today")
    counts = {status: sum(check.status == status for check in checks)
              for status in ("reproduced", "changed", "infeasible", "unverifiable")}
    print(f"{path}: " + ", ".join(f"{count} {status}" for status, count in counts.items()))
    return 1 if counts["changed"] or counts["infeasible"] else 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from viapoint.experiments.benchmark import EPSILONS, benchmark_jobs, runs_of
    from viapoint.experiments.benchmark_report import write_benchmark_report
    from viapoint.experiments.references import best_known, load_references, references_path, update_references
    from viapoint.experiments.runner import run_jobs
    from viapoint.experiments.suite import load_suite

    suite = load_suite(args.suite)
    if args.check_references:
        return _check_references(suite, references_path(args.suite))
    optimizers = list(dict.fromkeys(o.strip() for o in args.optimizers.split(",") if o.strip()))
    planned = benchmark_jobs(suite, optimizers, args.budget, args.seeds, args.quick)
    out = Path(args.out or Path("results") / f"benchmark-{suite.name}{'-quick' if args.quick else ''}")
    jobs = [p.job for p in planned]
    load_before = os.getloadavg()  # wall times are the machine's: what else ran beside them goes in the report
    if args.service:
        from viapoint.service.client import run_remote_jobs

        results, failures = run_remote_jobs(args.service, jobs, out, api_key=args.api_key)
    else:
        results, failures = run_jobs(jobs, out, workers=args.workers)
    references = references_path(args.suite)
    if args.update_references:
        print(f"references: {update_references(references, suite, results)} instance(s) improved in {references}")
    known = load_references(references)
    runs = runs_of(results, {p.instance.name: p.instance.family for p in planned}, best_known(known, results))
    from viapoint.optimizers import machine_info

    machine = machine_info()
    header = [f"`viapoint benchmark {' '.join(sys.argv[2:])}`" if sys.argv[1:2] == ["benchmark"] else "",
              f"Suite `{suite.name}`{' (quick subset)' if args.quick else ''}: "
              f"{len({p.instance.name for p in planned})} instances; optimisers {', '.join(optimizers)}; "
              f"budget {args.budget} evaluations; "
              f"{args.seeds} seed(s) per stochastic optimiser; {len(results)} of {len(jobs)} runs finished.",
              f"Targets f_best (1 + eps), eps = {', '.join(f'{e:g}' for e in EPSILONS)}; f_best from "
              f"`{references.name}` ({len(known)} instances) or these runs, the lower.",
              f"Machine: {machine.pop('cpu')}, {machine.pop('cores')} cores, {machine.pop('platform')}; versions: "
              + ", ".join(f"{k} {v}" for k, v in machine.items()) + ".",
              "Load average (1, 5, 15 min) before the runs: " + ", ".join(f"{v:.2f}" for v in load_before)
              + "; after: " + ", ".join(f"{v:.2f}" for v in os.getloadavg())
              + f" (with {args.workers} run(s) at a time on {os.cpu_count()} cores)."]
    report = write_benchmark_report(runs, out, title=f"Benchmark: suite {suite.name}", header=header)
    print(f"{len(results)} of {len(jobs)} runs done; report: {report}")
    for job, error in failures:
        print(f"failed: {job.key}: {error}", file=sys.stderr)
    return 1 if failures else 0


def _cmd_serve(args: argparse.Namespace) -> int:
    import logging

    import uvicorn

    from viapoint.service.app import create_app
    from viapoint.service.settings import Settings
    from viapoint.service.store import JobStore

    if not 0 < args.port < 65536:
        raise UsageError(f"--port: must be between 1 and 65535, got {args.port}")
    settings = Settings.from_env(host=args.host, port=args.port, workers=args.workers, db_path=args.db,
                                 dask_address=args.dask, api_key=args.api_key, api_key_file=args.api_key_file)
    JobStore(settings.db_path).close()  # migrated, or refused with the reason, before serving
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    engine = f"dask at {settings.dask_address}" if settings.dask_address else f"{settings.workers} local workers"
    print(f"viapoint service on http://{settings.host}:{settings.port} (docs at /docs), store {settings.db_path}, "
          f"{engine}", flush=True)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning")
    return 0


def _positive_int(text: str) -> int:
    """argparse type for counts such as --workers: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: {message}\n")


def _cmd_optimizers(args: argparse.Namespace) -> int:
    from viapoint.optimizers import OPTIMIZERS
    from viapoint.optimizers.external import NevergradOptions
    from viapoint.optimizers.peers import OMPL_PLANNERS, DrakeOptions, OMPLOptions
    from viapoint.optimizers.registry import PEER_VIA_POINTS

    for name, spec in OPTIMIZERS.items():
        options = ", ".join(f"{k}={v.default}" for k, v in spec.options.model_fields.items())
        print(f"{name:12s} {spec.description} (budget {spec.default_budget})\n  options: {options}")
    options = ", ".join(f"{k}={v.default}" for k, v in NevergradOptions.model_fields.items())
    print(f"{'ng:NAME':12s} Nevergrad's optimiser NAME (e.g. ng:CMA, ng:TwoPointsDE, ng:NGOpt) on the env's action "
          f"box, the nevergrad extra\n  options: {options}")
    options = ", ".join(f"{k}={v.default}" for k, v in OMPLOptions.model_fields.items())
    print(f"{'ompl:NAME':12s} OMPL's planner NAME ({', '.join(OMPL_PLANNERS)}), path simplification, toppra's "
          f"timing, as a {PEER_VIA_POINTS}-via-point plan (a peer), the peers extra\n  options: {options}")
    options = ", ".join(f"{k}={v.default}" for k, v in DrakeOptions.model_fields.items())
    print(f"{'drake:kto':12s} Drake's KinematicTrajectoryOptimization, least duration under the velocity and "
          f"acceleration limits, as a {PEER_VIA_POINTS}-via-point plan (a peer), the peers extra\n  options: {options}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="viapoint", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    solve = commands.add_parser("solve", help="optimise one trajectory")
    solve.add_argument("--scenario", required=True, help="shipped scenario name or a scenario file")
    solve.add_argument("--variant", help="a variant of the scenario (e.g. test2)")
    solve.add_argument("--optimizer", help=f"{DEFAULT_OPTIMIZER} (the default), bfgs, lbfgsb, cmaes, nelder-mead, "
                       "random, ng:NAME (Nevergrad's), ompl:NAME (OMPL's planner, a peer) or drake:kto "
                       "(Drake's, a peer)")
    solve.add_argument("--options", help="optimizer options, e.g. popsize=16,sigma0=0.3")
    solve.add_argument("--via-points", type=int, help="number of via points (default: the variant's, or 1)")
    solve.add_argument("--samples", type=int, help="samples N for the cost (default: the scenario's)")
    solve.add_argument("--weights", help="e.g. obstacle=1,time=1,power=0,position=1")
    solve.add_argument("--final", choices=["on-goal", "free"], default="on-goal",
                       help="final configuration moved onto the goal's IK set (default) or used as it is")
    solve.add_argument("--seed", type=int, default=0)
    solve.add_argument("--budget", type=int, help="most evaluations (default per optimizer)")
    solve.add_argument("--out", help="write the result JSON here")
    solve.add_argument("--plot", help="write the trajectory figure (PNG) here")
    solve.add_argument("--animate", help="write the motion as an animated GIF here")
    solve.set_defaults(handler=_cmd_solve)
    sweep = commands.add_parser("sweep", help="run a sweep config and write its tables and report")
    sweep.add_argument("config", help="a sweep config (YAML), e.g. experiments/paper.yaml")
    sweep.add_argument("--out", help="output folder (default results/<config name>)")
    sweep.add_argument("--workers", type=_positive_int, help="local worker processes (default: all cores)")
    sweep.add_argument("--service", help="submit to a running job service at this URL instead")
    sweep.add_argument("--api-key", help="the service's API key (or VIAPOINT_API_KEY)")
    sweep.set_defaults(handler=_cmd_sweep)
    bench = commands.add_parser("benchmark", help="run optimisers on a benchmark suite: ECDFs, profiles, report")
    bench.add_argument("suite", help="a shipped suite's name (default) or a suite file (YAML)")
    bench.add_argument("--optimizers", default="bfgs,lbfgsb,cmaes,nelder-mead,random",
                       help="comma-separated, built-in, ng:NAME (Nevergrad), ompl:NAME (OMPL) or drake:kto "
                       "(Drake), e.g. bfgs,cmaes,ng:DE,ompl:RRTConnect,drake:kto")
    bench.add_argument("--budget", type=_positive_int, default=3000, help="evaluations per run (default 3000)")
    bench.add_argument("--seeds", type=_positive_int, default=1, help="seeds per stochastic optimiser (default 1)")
    bench.add_argument("--quick", action="store_true", help="only the suite's quick subset")
    bench.add_argument("--out", help="output folder (default results/benchmark-<suite>)")
    bench.add_argument("--workers", type=_positive_int, help="local worker processes (default: all cores)")
    bench.add_argument("--service", help="submit to a running job service at this URL instead")
    bench.add_argument("--api-key", help="the service's API key (or VIAPOINT_API_KEY)")
    bench.add_argument("--update-references", action="store_true",
                       help="record this run's better feasible objectives in the suite's references file")
    bench.add_argument("--check-references", action="store_true",
                       help="run nothing: evaluate each reference's plan again on the suite's problems as they "
                       "are now, and say which no longer cost their objective (exit 1) or have no plan on file")
    bench.set_defaults(handler=_cmd_benchmark)

    serve = commands.add_parser("serve", help="run the HTTP job service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=_positive_int, help="local worker processes (default: all cores)")
    serve.add_argument("--dask", help="address of a Dask scheduler to run jobs on")
    serve.add_argument("--db", help="SQLite job store (default viapoint-jobs.db or VIAPOINT_DB)")
    serve.add_argument("--api-key-file", help="require the key in this file on every request but /health "
                       "(or VIAPOINT_API_KEY_FILE / VIAPOINT_API_KEY)")
    serve.add_argument("--api-key", help="the key itself (visible in ps: prefer --api-key-file)")
    serve.set_defaults(handler=_cmd_serve)
    simulate = commands.add_parser("simulate", help="replay a result in PyBullet's forward dynamics")
    simulate.add_argument("result", help="a result JSON (viapoint solve --out)")
    simulate.add_argument("--rate", type=float, default=1000.0, help="simulation rate in Hz (default 1000)")
    simulate.add_argument("--out", help="write the summary JSON and both replays, step by step, here")
    simulate.add_argument("--figure", help="write the tracking figure (PNG) here")
    simulate.set_defaults(handler=_cmd_simulate)
    retime = commands.add_parser("retime", help="the time-optimal timing of a result's path (toppra)")
    retime.add_argument("result", help="a result JSON (viapoint solve --out)")
    retime.add_argument("--acceleration", help="joint acceleration limits, rad/s² (e.g. 2,2), in place of the "
                        "problem's")
    retime.add_argument("--out", help="write the summary JSON and the time-optimal trajectory here")
    retime.add_argument("--rate", type=float, default=1000.0,
                        help="the trajectory's samples per second in --out (default 1000)")
    retime.set_defaults(handler=_cmd_retime)
    bound = commands.add_parser("bound", help="the least power criterion f3 any smooth motion reaches at a duration "
                                "(optimal control by direct collocation: CasADi + IPOPT)")
    bound.add_argument("--scenario", required=True, help="shipped scenario name or a scenario file (study arms: "
                       "capsule links, point or sphere obstacles)")
    bound.add_argument("--variant", help="a variant of the scenario (its limits; the weights do not matter)")
    bound.add_argument("--duration", required=True, help="T in seconds, or several separated by commas")
    bound.add_argument("--intervals", type=int, default=400, help="collocation intervals (even, default 400; the "
                       "starts are solved on half as many)")
    bound.add_argument("--starts", type=int, default=4, help="starting motions (default 4)")
    bound.add_argument("--out", help="write the bounds (JSON) here")
    bound.set_defaults(handler=_cmd_bound)
    export = commands.add_parser("export", help="a result's trajectory at a controller rate: t, q, qd, qdd, tau")
    export.add_argument("result", help="a result JSON (viapoint solve --out)")
    export.add_argument("--rate", type=float, default=1000.0, help="samples per second (default 1000)")
    export.add_argument("--format", choices=("csv", "json"), default="csv",
                        help="csv (one row per instant) or json (a ROS JointTrajectory); default csv")
    export.add_argument("--timing", choices=("planned", "retimed"), default="planned",
                        help="the plan's own timing or the time-optimal one of its path (toppra)")
    export.add_argument("--out", help="the file to write (default: beside the result, "
                        "RESULT-TIMING-RATEhz.FORMAT)")
    export.set_defaults(handler=_cmd_export)
    animate = commands.add_parser("animate", help="render a result's motion as an animated GIF")
    animate.add_argument("result", help="a result JSON (viapoint solve --out)")
    animate.add_argument("--out", required=True, help="the GIF to write")
    animate.add_argument("--frames", type=int, default=48, help="frames (default 48), played in real time")
    animate.set_defaults(handler=_cmd_animate)
    view = commands.add_parser("view", help="look at a result in 3-D in the browser (meshcat): robot, "
                               "obstacles, goal frame, tool path, the motion with a time slider")
    view.add_argument("result", help="a result JSON (viapoint solve --out)")
    view.add_argument("--html", help="write one self-contained HTML file here instead of serving it")
    view.add_argument("--for", dest="seconds", type=float, help="serve for this many seconds (default: until Ctrl-C)")
    view.set_defaults(handler=_cmd_view)
    scenarios = commands.add_parser("scenarios", help="list the shipped scenarios")
    scenarios.add_argument("--initial", action="store_true", help="also print initial-trajectory metrics")
    scenarios.set_defaults(handler=_cmd_scenarios)
    commands.add_parser("robots", help="list the robot catalogue").set_defaults(handler=_cmd_robots)
    commands.add_parser("optimizers", help="list the optimisers").set_defaults(handler=_cmd_optimizers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.handler(args)
        sys.stdout.flush()  # here, where a closed pipe can still be handled
        # the interpreter's last collection would walk every object the command left (0.5 s
        # after a solve): they die with the process, so it is spared them
        gc.freeze()
        return status
    except (UsageError, ValueError, KeyError, FileNotFoundError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"viapoint {args.command}: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader (``| head``) is gone: say nothing more, and let no flush at exit complain
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
