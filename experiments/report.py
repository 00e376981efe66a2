"""The sweep report: study-style tables, changes beside the study's, figures.

Everything is computed from the result JSON documents of a sweep; figures are
PNG files under ``DIR/figures`` drawn headless.
"""

from __future__ import annotations

import datetime
import os
import platform
from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from viapoint.env import load_scenario
from viapoint.env.motion.figures import draw_workspace, save_figure, workspace_axes
from viapoint.experiments.comparison import comparison_rows, ranking_rows, success
from viapoint.experiments.config import SweepConfig
from viapoint.experiments.fronts import draw_bound, front_section
from viapoint.optimizers import SolveRequest, software_versions
from viapoint.optimizers.front import non_dominated

__all__ = ["STUDY_CHANGES", "STUDY_CPU_S", "write_report"]

#: Changes relative to the initial trajectory that the study reports: (time %, power %).
STUDY_CHANGES = {
    "paper-two-link": {"test1": (19.2, 15.8), "test2": (65.1, -16.5), "test3": (16.9, -27.9)},
    "paper-elbow": {"test1": (5.7, 42.6), "test2": (30.1, -25.6), "test3": (1.0, -24.9)},
}
#: CPU times the study reports (s, Pentium 4 2.4 GHz, Matlab).
STUDY_CPU_S = {
    "paper-two-link": {"initial": 1, "test1": 81, "test2": 83, "test3": 129},
    "paper-elbow": {"initial": 25, "test1": 251, "test2": 259, "test3": 403},
}

_WHY = """## Where ours agree with the study, where they differ, and why

- **Power.** When the power criterion is switched on (test2, test3) both optimisers
  lower f3 below the initial trajectory's, as the study does; with it off (test1) the
  motion costs more power, as in the study. The directions agree; the sizes cannot be
  compared directly, since the study's absolute power figures do not follow from the
  definitions it states (see docs/problem.md).
- **Time.** The study's durations grow in every test; ours shrink wherever the time
  criterion is not held back by the power one. Our time term is (T / T_ref)² with
  weight 1, and once the obstacles are cleared nothing else resists it in test1, so
  the duration goes to its lower bound 0.5 T_ref. In the study the obstacle index
  seems to have dominated (its avoidance routes are slower); we cannot tell its
  scaling from the text. With power on, our optimum is a compromise: for these arms a
  faster motion past the obstacles also holds the links against gravity for less
  time, so shorter motions need not cost more f3.
- **Obstacles.** Our elbow obstacles are an interpretation (the study gives none),
  placed on the initial trajectory, and our links are capsules of 0.05 m radius: the
  initial trajectories collide, as the study reports for the two-link arm.
  {feasible}
- **Two via points.** They can represent every one-via-point spline, so test3 is
  never worse than test2 at its optimum; BFGS shows it, CMA-ES at 6000 evaluations
  in 12 dimensions does not always converge that far.
- **CPU time.** The study reports 81–403 s in Matlab on a 2.4 GHz Pentium 4; one
  evaluation here is well under a millisecond, so each job takes seconds. A
  different machine and language: context, not a speed-up claim.
"""

_ROWS = (
    ("duration (s)", "duration_s", "{:.2f}"),
    ("mean power (W)", "mean_power_W", "{:.2f}"),
    ("energy (J)", "energy_J", "{:.1f}"),
    ("f3 = ∫Σ(u·q̇)² (W²s)", "power_sq_integral", "{:.1f}"),
    ("clearance (m)", "clearance_m", "{:.3f}"),
    ("end-effector error (m)", "ee_error_m", "{:.1e}"),
    ("f3 / bound ΔPE²/(nT)", "f3_over_bound", "{:.2f}"),
    ("T / T_toppra (time-optimal under the limits)", "duration_over_time_optimal", "{:.2f}"),
)


def _median_spread(values: list[float], fmt: str) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "–"
    median = float(np.median(values))
    if len(values) == 1 or np.ptp(values) == 0:
        return fmt.format(median)
    return f"{fmt.format(median)} ({fmt.format(min(values))}–{fmt.format(max(values))})"


def _group(results: list[dict]) -> dict:
    groups: dict = defaultdict(list)
    for r in results:
        groups[r["scenario"], r["variant"], r["optimizer"]["name"]].append(r)
    return groups


def _representative(runs: list[dict]) -> dict:
    """The run of median objective (the lower middle for an even count)."""
    ordered = sorted(runs, key=lambda r: r["objective"])
    return ordered[(len(ordered) - 1) // 2]


def _change(result: dict, key: str) -> float:
    initial = result["initial_metrics"][key]
    return 100.0 * (result["metrics"][key] / initial - 1.0)


def _study_table(scenario: str, optimizer: str, variants: list[str], groups: dict, study: bool) -> list[str]:
    runs = {v: groups.get((scenario, v, optimizer), []) for v in variants}
    present = [v for v in variants if runs[v]]
    if not present:
        return []
    initial = runs[present[0]][0]["initial_metrics"]
    head = "| | initial | " + " | ".join(present) + " |"
    lines = [f"**{optimizer}** (median over seeds, range in brackets)", "", head,
             "|---" * (len(present) + 2) + "|"]
    for label, key, fmt in _ROWS:
        cells = [_median_spread([initial.get(key)], fmt)]
        cells += [_median_spread([r["metrics"].get(key) for r in runs[v]], fmt) for v in present]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| evaluations | – | " + " | ".join(
        _median_spread([r["evaluations"] for r in runs[v]], "{:.0f}") for v in present) + " |")
    lines.append("| wall time (s) | – | " + " | ".join(
        _median_spread([r["wall_time_s"] for r in runs[v]], "{:.1f}") for v in present) + " |")
    if study and scenario in STUDY_CPU_S:
        lines.append(f"| study CPU time (s) | {STUDY_CPU_S[scenario]['initial']} | " + " | ".join(
            str(STUDY_CPU_S[scenario].get(v, "–")) for v in present) + " |")
    lines.append("| feasible (the verdict) | " + ("no" if initial["collision"] else "yes") + " | "
                 + " | ".join(f"{sum(map(success, runs[v]))}/{len(runs[v])}" for v in present) + " |")
    return [*lines, ""]


def _changes_table(scenario: str, variants: list[str], optimizers: list[str], groups: dict, study: dict) -> list[str]:
    head = "| variant | " + " | ".join(f"{o}: time / f3 / mean power" for o in optimizers)
    head += " | study: time / power |" if study else " |"
    lines = [head, "|---" * (len(optimizers) + 1 + bool(study)) + "|"]
    for v in variants:
        cells = []
        for o in optimizers:
            runs = groups.get((scenario, v, o))
            if not runs:
                cells.append("–")
                continue
            r = _representative(runs)
            cells.append(" / ".join(f"{_change(r, k):+.1f} %" for k in
                                    ("duration_s", "power_sq_integral", "mean_power_W")))
        if study:
            t, p = study.get(v, (None, None))
            cells.append("–" if t is None else f"{t:+.1f} % / {p:+.1f} %")
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _agreement(scenario: str, variants: list[str], optimizers: list[str], groups: dict, study: dict) -> list[str]:
    if not study:
        return []
    sentences = []
    for o in optimizers:
        same_time, same_power, count = 0, 0, 0
        for v in variants:
            if (scenario, v, o) not in groups or v not in study:
                continue
            r = _representative(groups[scenario, v, o])
            count += 1
            same_time += np.sign(_change(r, "duration_s")) == np.sign(study[v][0])
            same_power += np.sign(_change(r, "power_sq_integral")) == np.sign(study[v][1])
        if count:
            sentences.append(f"With {o}, the direction of the time change agrees with the study in "
                             f"{same_time} of {count} variants and that of the power change in "
                             f"{same_power} of {count}.")
    return [" ".join(sentences), ""] if sentences else []


def _problem(result: dict):
    return SolveRequest.model_validate(result["request"]).problem()


def _representatives(scenario: str, variants: list[str], optimizers: list[str], groups: dict):
    """(row, column, variant, optimizer, median-cost result, its rebuilt problem) per present cell."""
    for row, o in enumerate(optimizers):
        for col, v in enumerate(variants):
            runs = groups.get((scenario, v, o))
            if runs:
                result = _representative(runs)
                with _problem(result) as problem:
                    yield row, col, v, o, result, problem


def _animation(scenario: str, variants: list[str], optimizers: list[str], groups: dict,
               path: Path) -> tuple[Path, str] | None:
    """A GIF of the first optimiser's median-cost plan of the study's fullest variant (test3),
    or of the last variant."""
    from viapoint.env.motion.animate import write_gif

    variant = "test3" if "test3" in variants else variants[-1]
    runs = groups.get((scenario, variant, optimizers[0]))
    if not runs:
        return None
    result = _representative(runs)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _problem(result) as problem:
        write_gif(problem, np.asarray(result["design_vector"]), path)
    return path, variant


def _poses_figure(scenario: str, variants: list[str], optimizers: list[str], groups: dict, path: Path) -> Path:
    figure = Figure(figsize=(4.2 * len(variants), 4.0 * len(optimizers)))
    for row, col, v, o, result, problem in _representatives(scenario, variants, optimizers, groups):
        ax = workspace_axes(figure, problem, (len(optimizers), len(variants), row * len(variants) + col + 1))
        draw_workspace(ax, problem, problem.initial_x, "0.6", "initial", poses=3)
        draw_workspace(ax, problem, np.asarray(result["design_vector"]), "tab:blue", "optimised")
        dims = 2 if problem.planar else 3
        for obstacle in problem.scene.obstacles:
            ax.scatter(*np.asarray(obstacle.position)[:dims], color="crimson", marker="X", s=60)
        ax.scatter(*problem.goal[:dims], color="green", marker="*", s=110)
        m = result["metrics"]
        ax.set_title(f"{v} · {o}\nT={m['duration_s']:.2f} s  f3={m['power_sq_integral']:.1f}  "
                     f"clearance={m['clearance_m']:.2f} m", fontsize=9)
    figure.suptitle(f"{scenario}: poses at seven instants (grey: initial trajectory)")
    figure.tight_layout()
    return save_figure(figure, path)


#: Panels per row of a per-variant figure: a sweep of seven variants wraps onto three rows
#: instead of one strip 9 times as wide as it is high.
PANEL_COLUMNS = 3


def _panel_figure(panels: int, width: float, height: float) -> tuple[Figure, int, int]:
    """A figure for ``panels`` panels of ``width`` x ``height`` inches, at most ``PANEL_COLUMNS`` a row."""
    columns = min(panels, PANEL_COLUMNS)
    rows = -(-panels // columns)
    return Figure(figsize=(width * columns, height * rows + 0.4)), rows, columns


def _joints_figure(scenario: str, variants: list[str], optimizers: list[str], groups: dict, path: Path) -> Path:
    figure, rows, columns = _panel_figure(len(variants), 4.5, 3.8)
    styles = ["-", ":", "-.", (0, (5, 1))]
    axes: dict = {}
    for row, col, v, o, result, problem in _representatives(scenario, variants, optimizers, groups):
        ax = axes.get(col)
        if ax is None:
            ax = axes[col] = figure.add_subplot(rows, columns, col + 1)
            motion = problem.spline(problem.initial_x).sample_uniform(200)
            for j in range(problem.dof):
                ax.plot(motion.t, motion.q[:, j], "--", color=f"C{j}", alpha=0.6, label=f"q{j + 1} initial")
            ax.set_title(v)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("rad")
            ax.grid(alpha=0.3)
        motion = problem.spline(np.asarray(result["design_vector"])).sample_uniform(200)
        for j in range(problem.dof):
            ax.plot(motion.t, motion.q[:, j], linestyle=styles[row % len(styles)], color=f"C{j}",
                    label=f"q{j + 1} {o}")
    for col, ax in axes.items():
        if col == min(axes):
            ax.legend(fontsize=7)
    figure.suptitle(f"{scenario}: joint positions, initial (dashed) against optimised")
    figure.tight_layout()
    return save_figure(figure, path)


def _log_axes(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)


def _convergence_figure(scenario: str, variants: list[str], optimizers: list[str], groups: dict,
                        path: Path) -> Path:
    figure, rows, columns = _panel_figure(len(variants), 4.5, 3.6)
    for col, v in enumerate(variants):
        ax = figure.add_subplot(rows, columns, col + 1)
        for k, o in enumerate(optimizers):
            for n, result in enumerate(groups.get((scenario, v, o), [])):
                history = np.asarray(result["history"] + [[result["evaluations"], result["history"][-1][1]]])
                ax.step(history[:, 0], history[:, 1], where="post", color=f"C{k}", alpha=0.8,
                        label=o if n == 0 else None)
        _log_axes(ax, "evaluations", "best cost f", v)
    figure.suptitle(f"{scenario}: convergence (every seed)")
    figure.tight_layout()
    return save_figure(figure, path)


def _pareto_figure(scenario_results: dict[str, list[dict]], path: Path) -> Path:
    figure = Figure(figsize=(5.5 * len(scenario_results), 4.4))
    for col, (scenario, results) in enumerate(scenario_results.items()):
        ax = figure.add_subplot(1, len(scenario_results), col + 1)
        ok = [r for r in results if success(r)]
        points = np.array([[r["metrics"]["duration_s"], r["metrics"]["power_sq_integral"]] for r in ok])
        if len(points):
            weights = [r["weights"]["power"] / max(r["weights"]["time"], 1e-12) for r in ok]
            shown = ax.scatter(points[:, 0], points[:, 1], c=np.log10(np.maximum(weights, 1e-3)), cmap="viridis")
            front = non_dominated(points)
            ax.plot(points[front, 0], points[front, 1], color="k", linewidth=1, label="non-dominated")
            figure.colorbar(shown, ax=ax, label="log10(power weight / time weight)")
        initial = results[0]["initial_metrics"]
        ax.scatter([initial["duration_s"]], [initial["power_sq_integral"]], marker="s", color="crimson",
                   label="initial (collides)" if initial["collision"] else "initial")
        draw_bound(ax, [r["metrics"] for r in ok])
        _log_axes(ax, "duration T (s)", "f3 = ∫Σ(u·q̇)² (W²s)", scenario)
    figure.suptitle("Time against power: collision-free, on-target solutions of the weight sweep")
    figure.tight_layout()
    return save_figure(figure, path)


def _comparison(results: list[dict]) -> list[str]:
    lines = ["Per problem (costs of different problems are not comparable, so none is pooled):", "",
             "| problem | optimizer | jobs | feasible | median cost | median excess over the problem's best | "
             "median evaluations to 1 % of final | median evaluations | median wall time (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in comparison_rows(results):
        lines.append(
            f"| {row['scenario']} {row['variant']} | {row['optimizer']} | {row['jobs']} | {row['success_rate']:.0%} | "
            f"{row['median_objective']:.4g} | {row['median_excess']:.2%} | {row['median_evaluations_to_1pct']:.0f} | "
            f"{row['median_evaluations']:.0f} | {row['median_wall_time_s']:.2f} |")
    lines += ["", "Over every problem, by scale-free measures only: each run's excess (f − f_best) / |f_best| "
              "over its problem's best run, and the optimiser's rank by median cost within each problem:", "",
              "| optimizer | problems | jobs | feasible | median excess | mean rank |", "|---|---|---|---|---|---|"]
    for row in ranking_rows(results):
        lines.append(f"| {row['optimizer']} | {row['problems']} | {row['jobs']} | {row['success_rate']:.0%} | "
                     f"{row['median_excess']:.2%} | {row['mean_rank']:.2f} |")
    return [*lines, ""]


def _ordered(values) -> list[str]:
    return list(dict.fromkeys(values))


def write_report(config: SweepConfig, results: list[dict], out_dir: str | Path, command: str = "") -> Path:
    """Write ``report.md`` and its figures; returns the report's path."""
    out_dir = Path(out_dir)
    figures = out_dir / "figures"
    every, results = results, [r for r in results if r.get("kind", "solve") == "solve"]
    groups = _group(results)
    optimizers = _ordered(r["optimizer"]["name"] for r in results)
    versions = software_versions()
    lines = [
        f"# {config.name}",
        "",
        config.description.strip(),
        "",
        f"{len(every)} jobs · generated {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC on "
        f"{platform.machine()} with {os.cpu_count()} cores · viapoint {versions['viapoint']}, "
        f"pybullet {versions['pybullet']}, numpy {versions['numpy']}, scipy {versions['scipy']}, cma {versions['cma']}",
        "",
    ]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["Metrics are recomputed on the dense grid ((N − 1)·20 + 1 samples, which holds the cost grid); "
              "f3 is the study's mechanical-power criterion ∫Σ(uᵢq̇ᵢ)²dt, mean power is energy / duration with "
              "energy ∫Σ|uᵢq̇ᵢ|dt.", ""]
    by_scenario: dict[str, list[dict]] = defaultdict(list)
    for r in results:
        by_scenario[r["scenario"]].append(r)
    sweep = any(isinstance(w, list) for v in config.variants for w in (v.weights or {}).values())
    references = {s: load_scenario(s).reference_duration for s in config.scenarios}
    fronts = front_section(every, references, figures, out_dir)
    for scenario, scenario_results in by_scenario.items():
        variants = _ordered(r["variant"] for r in scenario_results)
        lines += [f"## {scenario}", ""]
        study = STUDY_CHANGES.get(scenario, {}) if config.compare_with == "study" else {}
        if not sweep:
            for o in optimizers:
                lines += _study_table(scenario, o, variants, groups, bool(study))
            lines += ["Changes relative to the initial trajectory (the median-cost run of each variant):", ""]
            lines += _changes_table(scenario, variants, optimizers, groups, study)
            lines += _agreement(scenario, variants, optimizers, groups, study)
            poses = _poses_figure(scenario, variants, optimizers, groups, figures / f"{scenario}-poses.png")
            joints = _joints_figure(scenario, variants, optimizers, groups, figures / f"{scenario}-joints.png")
            lines += [f"![poses]({poses.relative_to(out_dir)})", "", f"![joints]({joints.relative_to(out_dir)})", ""]
            motion = _animation(scenario, variants, optimizers, groups, figures / f"{scenario}-motion.gif")
            if motion is not None:
                lines += [f"The {motion[1]} plan of {optimizers[0]} in motion (real time):", "",
                          f"![motion]({motion[0].relative_to(out_dir)})", ""]
        curves = _convergence_figure(scenario, variants, optimizers, groups, figures / f"{scenario}-convergence.png")
        lines += [f"![convergence]({curves.relative_to(out_dir)})", ""]
    if sweep:
        front = _pareto_figure(by_scenario, figures / "time-power-front.png")
        lines += ["## Time against power: the weight sweep", "", f"![front]({front.relative_to(out_dir)})", ""]
    lines += fronts
    if results:
        lines += ["## Optimisers compared", "", *_comparison(results)]
    if config.compare_with == "study":
        ok = sum(map(success, results))
        feasible = (f"All {ok} optimised trajectories above are feasible (collision-free on the dense grid, within "
                    "the goal tolerance, inside the limits), as the study reports for its own." if ok == len(results)
                    else f"{ok} of {len(results)} optimised trajectories above are feasible; the others are not "
                    "(their verdicts are in the result files), unlike the study's.")
        lines += [_WHY.replace("{feasible}", feasible)]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
