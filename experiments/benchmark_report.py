"""A benchmark's report: ECDFs of targets reached, performance profiles, box plots per family,
tables, and the same numbers as CSV (``runs.csv``, ``ecdf.csv``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from viapoint.experiments.benchmark import EPSILONS, MOTION, Run, performance_profile

__all__ = ["median_to_target", "write_benchmark_report"]

TAUS = np.logspace(0, 3, 121)


def _runtime_grid(runs: list[Run], index: int) -> np.ndarray:
    """Log-spaced x values spanning every runtime (index 0: evaluations, 1: seconds)."""
    values = [t[index] for r in runs for t in r.to_target.values() if t is not None]
    values += [r.evaluations if index == 0 else r.seconds for r in runs]
    low = 1.0 if index == 0 else max(min(values, default=1.0) / 2, 1e-3)
    return np.logspace(np.log10(low), np.log10(max(max(values, default=1.0), low * 10)), 200)


def ecdf(runs: list[Run], index: int, grid: np.ndarray) -> dict[str, np.ndarray]:
    """Per optimiser, the share of its (run, target) pairs reached by each x of ``grid``."""
    out = {}
    for optimizer in sorted({r.optimizer for r in runs}):
        times = np.array([np.inf if t is None else t[index] for r in runs if r.optimizer == optimizer
                          for t in r.to_target.values()])
        out[optimizer] = (times[None, :] <= grid[:, None]).mean(axis=1)
    return out


def _figures(runs: list[Run], out_dir: Path) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = ", ".join(f"{e:g}" for e in EPSILONS)
    figures = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, index, label in ((axes[0], 0, "evaluations"), (axes[1], 1, "wall time (s)")):
        grid = _runtime_grid(runs, index)
        for k, (optimizer, share) in enumerate(ecdf(runs, index, grid).items()):
            ax.step(grid, share, where="post", label=optimizer, color=f"C{k}")
        ax.set(xscale="log", xlabel=label, ylabel="share of (run, target) pairs reached", ylim=(0, 1.02))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"ECDF of targets f_best (1 + eps), eps = {targets}; infeasible results reach none")
    fig.tight_layout()
    fig.savefig(out_dir / "ecdf.png", dpi=110)
    plt.close(fig)
    figures.append(("ecdf.png", "ECDF of (run, target) pairs reached against evaluations and wall time"))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    measures = ((axes[0], lambda r: np.inf if r.to_feasible is None else max(r.to_feasible[1], 1e-6),
                 "time to a feasible plan"),
                (axes[1], lambda r: r.objective if r.feasible else np.inf, "final objective (feasible)"))
    for ax, measure, title in measures:
        for k, (optimizer, share) in enumerate(performance_profile(runs, measure, TAUS).items()):
            ax.step(TAUS, share, where="post", label=optimizer, color=f"C{k}")
        ax.set(xscale="log", xlabel="tau (ratio to the best optimiser on the instance)",
               ylabel="share of instances within tau", title=title, ylim=(0, 1.02))
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out_dir / "profiles.png", dpi=110)
    plt.close(fig)
    figures.append(("profiles.png", "Dolan-Moré performance profiles (median over seeds per instance)"))

    families = sorted({r.family for r in runs}, key=lambda f: [r.family for r in runs].index(f))
    optimizers = sorted({r.optimizer for r in runs})
    columns = min(len(families), 5)
    rows = -(-len(families) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(2.4 * columns + 0.8, 3.4 * rows + 0.4), sharey=True,
                             squeeze=False)
    for ax in axes.flat[len(families):]:
        ax.set_visible(False)
    for ax, family in zip(axes.flat, families, strict=False):
        data, failed = [], []
        for optimizer in optimizers:
            mine = [r for r in runs if r.family == family and r.optimizer == optimizer]
            data.append([max(r.excess, 1e-7) for r in mine if np.isfinite(r.excess)] or [np.nan])
            failed.append(sum(not np.isfinite(r.excess) for r in mine))
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(optimizers) + 1), optimizers, rotation=70, fontsize=7)
        for k, count in enumerate(failed, start=1):
            if count:
                ax.annotate(f"{count}✗", (k, 0.97), xycoords=("data", "axes fraction"), ha="center", va="top",
                            fontsize=7, color="C3")
        ax.set(yscale="log", title=family)
        ax.title.set_fontsize(8)
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("(f - f_best) / f_best (floor 1e-7)")
    fig.suptitle("final objective above the best known, per family; ✗ = infeasible results", fontsize=9)
    fig.tight_layout()
    fig.savefig(out_dir / "families.png", dpi=110)
    plt.close(fig)
    figures.append(("families.png", "final objective per family (box plots; failures counted above)"))
    return figures


def _number(value: float) -> str:
    """3 significant digits below 1000, whole numbers with thousands separators above (2,000, not 2e+03)."""
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3g}"


def _median(values) -> str:
    values = [v for v in values if v is not None]
    return "–" if not values else _number(float(np.median(values)))


def median_to_target(runtimes: list[float | None]) -> float | None:
    """The median runtime to a target over all runs, a run that never reaches it counted as
    infinitely slow: None when fewer than half reach it.  Taken over every run, so that the
    medians of two targets compare (over the runs that reach each, a harder target's median
    can come out lower than an easier one's)."""
    if not runtimes:
        return None
    median = float(np.median([np.inf if t is None else t for t in runtimes]))
    return None if not np.isfinite(median) else median


def _tables(runs: list[Run]) -> list[str]:
    optimizers = sorted({r.optimizer for r in runs})
    lines = ["| optimizer | runs | feasible | median (f - f_best)/f_best | median evaluations | median wall (s) | "
             + " | ".join(f"reached {e:g}" for e in EPSILONS) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(EPSILONS)]
    for optimizer in optimizers:
        mine = [r for r in runs if r.optimizer == optimizer]
        excess = [r.excess for r in mine]
        reached = [f"{np.mean([r.to_target[e] is not None for r in mine]):.0%}" for e in EPSILONS]
        lines.append(f"| {optimizer} | {len(mine)} | {np.mean([r.feasible for r in mine]):.0%} | "
                     f"{_number(float(np.median(excess)))} | {_median([r.evaluations for r in mine])} | "
                     f"{_median([r.seconds for r in mine])} | " + " | ".join(reached) + " |")
    lines += ["", "Median evaluations / wall seconds to each target over all of an optimiser's runs, a run that "
              "never reaches it counted as infinitely slow (– where fewer than half reach it), and how many reach it:",
              "", "| optimizer | " + " | ".join(f"eps {e:g}" for e in EPSILONS) + " |",
              "|---|" + "---|" * len(EPSILONS)]
    for optimizer in optimizers:
        mine = [r for r in runs if r.optimizer == optimizer]
        cells = []
        for e in EPSILONS:
            times = [r.to_target[e] for r in mine]
            evaluations = median_to_target([None if t is None else t[0] for t in times])
            seconds = median_to_target([None if t is None else t[1] for t in times])
            reached = f"{sum(t is not None for t in times)}/{len(times)}"
            cells.append(f"– ({reached})" if evaluations is None else
                         f"{_number(evaluations)} / {_number(seconds)} s ({reached})")
        lines.append(f"| {optimizer} | " + " | ".join(cells) + " |")
    return lines


def _motions(runs: list[Run]) -> list[str]:
    """Per family and optimiser, the medians of the feasible runs' motions; then, for each pair
    of optimisers, their ratios on the instances both solve."""
    def value(run: Run, key: str) -> float | None:
        v = run.motion.get(key)
        return None if v is None else 1e3 * v if key == "clearance_m" else v

    lines = ["Medians over each optimiser's feasible runs (time to feasible: over all its runs, – where under "
             "half get there):", "",
             "| family | optimizer | feasible | time to feasible (s) | " + " | ".join(MOTION.values()) + " |",
             "|---|---|---|---|" + "---|" * len(MOTION)]
    for family in dict.fromkeys(r.family for r in runs):
        for optimizer in sorted({r.optimizer for r in runs if r.family == family}):
            mine = [r for r in runs if r.family == family and r.optimizer == optimizer]
            solved = [r for r in mine if r.feasible]
            first = median_to_target([None if r.to_feasible is None else r.to_feasible[1] for r in mine])
            lines.append(f"| {family} | {optimizer} | {len(solved)}/{len(mine)} | "
                         f"{'–' if first is None else _number(first)} | "
                         + " | ".join(_median([value(r, k) for r in solved]) for k in MOTION) + " |")
    optimizers = sorted({r.optimizer for r in runs})
    pairs = [(a, b) for i, a in enumerate(optimizers) for b in optimizers[i + 1:]]
    if pairs:
        lines += ["", "Head to head on the instances both solve (median of the per-instance ratio a / b over "
                  "their seeds' medians):", "",
                  "| a | b | both solve | duration | energy | f3 | joint path |", "|---|---|---|---|---|---|---|"]
    for a, b in pairs:
        both = [i for i in dict.fromkeys(r.instance for r in runs)
                if any(r.feasible for r in runs if r.instance == i and r.optimizer == a)
                and any(r.feasible for r in runs if r.instance == i and r.optimizer == b)]

        def ratio(key: str, a=a, b=b, both=both) -> str:
            values = []
            for instance in both:
                mine, theirs = ([r.motion.get(key) for r in runs if r.instance == instance and r.optimizer == o
                                 and r.feasible and r.motion.get(key) is not None] for o in (a, b))
                if mine and theirs and np.median(theirs) > 0:
                    values.append(float(np.median(mine) / np.median(theirs)))
            return _median(values)

        lines.append(f"| {a} | {b} | {len(both)} | {ratio('duration_s')} | {ratio('energy_J')} | "
                     f"{ratio('power_sq_integral')} | {ratio('path_length_rad')} |")
    return lines


def _winners(runs: list[Run]) -> list[str]:
    """Per family: the optimiser with most feasible results, ties broken by the median excess."""
    seeds = max((len({r.seed for r in runs if r.optimizer == o and r.instance == i})
                 for o, i in {(r.optimizer, r.instance) for r in runs}), default=0)
    lines = [f"Over {seeds} seed(s) per instance and optimiser"
             + ("; with one seed a win can be one lucky run: read it with the profiles below." if seeds < 2 else
                ": the medians are over the seeds and the family's instances."), "",
             "| family | instances | best optimiser | its feasible share | its median excess | runner-up |",
             "|---|---|---|---|---|---|"]
    families = list(dict.fromkeys(r.family for r in runs))
    for family in families:
        mine = [r for r in runs if r.family == family]
        scores = []
        for optimizer in sorted({r.optimizer for r in mine}):
            own = [r for r in mine if r.optimizer == optimizer]
            scores.append((-np.mean([r.feasible for r in own]), float(np.median([r.excess for r in own])), optimizer))
        scores.sort()
        best, second = scores[0], scores[1] if len(scores) > 1 else None
        lines.append(f"| {family} | {len({r.instance for r in mine})} | {best[2]} | {-best[0]:.0%} | {best[1]:.3g} | "
                     + ("–" if second is None else f"{second[2]} ({-second[0]:.0%}, {second[1]:.3g})") + " |")
    return lines


def _write_csv(runs: list[Run], out_dir: Path) -> None:
    with (out_dir / "runs.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["instance", "family", "optimizer", "seed", "feasible", "objective", "f_best", "excess",
                         "evaluations", "wall_time_s", "feasible_at_evaluations", "feasible_at_s"]
                        + [f"eps_{e:g}_{unit}" for e in EPSILONS for unit in ("evaluations", "s")] + list(MOTION))
        for r in runs:
            row = [r.instance, r.family, r.optimizer, r.seed, r.feasible, r.objective, r.f_best, r.excess,
                   r.evaluations, r.seconds, *(r.to_feasible or ("", ""))]
            for e in EPSILONS:
                row += list(r.to_target[e] or ("", ""))
            writer.writerow(row + [r.motion.get(key, "") for key in MOTION])
    with (out_dir / "ecdf.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["optimizer", "axis", "x", "share_reached"])
        for index, axis in ((0, "evaluations"), (1, "seconds")):
            grid = _runtime_grid(runs, index)
            for optimizer, share in ecdf(runs, index, grid).items():
                writer.writerows([optimizer, axis, f"{x:.6g}", f"{s:.6g}"] for x, s in zip(grid, share, strict=True))


def write_benchmark_report(runs: list[Run], out_dir: str | Path, *, title: str, header: list[str]) -> Path:
    """``report.md`` with its figures and CSV in ``out_dir``; ``header`` lines go under the title."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_csv(runs, out_dir)
    lines = [f"# {title}", "", *header, ""]
    if not runs:
        lines.append("No finished runs yet.")
    else:
        lines += ["## Summary", "", *_tables(runs), "", "## Where each wins", "", *_winners(runs), "",
                  "## The motions", "", *_motions(runs), ""]
        for name, caption in _figures(runs, out_dir):
            lines += [f"### {caption}", "", f"![{caption}]({name})", ""]
        lines += ["The numbers: `runs.csv` (a row per run, runtimes to each target), `ecdf.csv` (the curves).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
