"""The time-power fronts of a sweep: epsilon-constraint fronts beside the weighted-sum one.

Each front is a set of (T, f3) points of feasible plans, both minimised. Fronts of one
scenario are compared by their hypervolume against one reference point, drawn with
the physical bound f3 >= dPE^2 / (n T), and read out as a trade-off for a user.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from viapoint.env.motion.figures import save_figure
from viapoint.experiments.optimal_control import optimum_curve
from viapoint.optimizers.front import non_dominated

__all__ = ["Front", "draw_bound", "front_section", "fronts_of", "hypervolume"]

#: The reference point sits this factor beyond the largest T and f3 of a scenario's fronts.
REFERENCE_MARGIN = 1.1


class Front:
    """One front: a label and its feasible points (T, f3) with their metrics."""

    def __init__(self, label: str, scenario: str, points: list[dict], kind: str, via_points: int,
                 optimizer: str) -> None:
        self.label, self.scenario, self.kind = label, scenario, kind
        self.via_points, self.optimizer = via_points, optimizer
        coordinates = np.array([[p["duration_s"], p["metrics"]["power_sq_integral"]] for p in points]).reshape(-1, 2)
        kept = non_dominated(coordinates) if len(points) else np.array([], dtype=int)
        self.points = [points[i] for i in kept]
        self.coordinates = coordinates[kept]

    def __len__(self) -> int:
        return len(self.points)


def hypervolume(coordinates: np.ndarray, reference: tuple[float, float]) -> float:
    """Area dominated by a non-dominated set of (T, f3) points (rows sorted by T) and bounded
    by ``reference``; points beyond the reference add nothing."""
    inside = coordinates[(coordinates[:, 0] < reference[0]) & (coordinates[:, 1] < reference[1])]
    if not len(inside):
        return 0.0
    right = np.append(inside[1:, 0], reference[0])
    return float(np.sum((right - inside[:, 0]) * (reference[1] - inside[:, 1])))


def fronts_of(results: list[dict]) -> dict[str, list[Front]]:
    """Per scenario: each epsilon-constraint result's front, and the weighted-sum front of the
    single solves (one per optimiser)."""
    out: dict[str, list[Front]] = defaultdict(list)
    sums: dict = defaultdict(list)
    for r in results:
        if r.get("kind") == "front":
            label = f"ε-constraint, {r['via_points']} via · {r['optimizer']['name']}"
            feasible = [p for p in r["points"] if p["feasible"]]
            out[r["scenario"]].append(Front(label, r["scenario"], feasible, "epsilon", r["via_points"],
                                            r["optimizer"]["name"]))
        elif r.get("kind", "solve") == "solve" and r["status"] == "succeeded" and r["feasible"]:
            point = {"duration_s": r["metrics"]["duration_s"], "metrics": r["metrics"], "variant": r["variant"]}
            sums[r["scenario"], r["via_points"], r["optimizer"]["name"]].append(point)
    for (scenario, via, optimizer), points in sums.items():
        out[scenario].append(Front(f"weighted sum, {via} via · {optimizer}", scenario, points, "weighted", via,
                                   optimizer))
    return out


def _reference(fronts: list[Front]) -> tuple[float, float]:
    """Beyond the epsilon-constraint fronts' largest T and f3 (their shortest duration's):
    a weighted-sum point of more power than any of those adds no hypervolume."""
    chosen = [f for f in fronts if f.kind == "epsilon" and len(f)] or [f for f in fronts if len(f)]
    every = np.vstack([f.coordinates for f in chosen])
    return REFERENCE_MARGIN * every[:, 0].max(), REFERENCE_MARGIN * every[:, 1].max()


def _figure(scenario: str, fronts: list[Front], path: Path, optimum: np.ndarray) -> Path:
    figure = Figure(figsize=(7.0, 4.8))
    ax = figure.add_subplot(1, 1, 1)
    index_of: dict[str, int] = {}
    for front in fronts:
        if not len(front):
            continue
        second = index_of.setdefault(front.optimizer, len(index_of)) % 2
        if front.kind == "epsilon":  # one optimiser's front over another's: both must show
            style = dict(marker="ox"[second], linestyle="-" if not second else "--", linewidth=1.2,
                         markerfacecolor="none" if not second else None, markersize=7 if not second else 6)
        else:
            style = dict(marker="sD"[second], linestyle="none", alpha=0.8)
        ax.plot(front.coordinates[:, 0], front.coordinates[:, 1], label=front.label, **style)
    draw_bound(ax, [p["metrics"] for f in fronts for p in f.points])
    if len(optimum):
        ax.plot(optimum[:, 0], optimum[:, 1], color="k", linewidth=1.6, label="optimal-control optimum (collocation)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("duration T (s)")
    ax.set_ylabel("f3 = ∫Σ(u·q̇)² dt (W²s)")
    ax.set_title(f"{scenario}: time against power (feasible plans)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    figure.tight_layout()
    return save_figure(figure, path)


def draw_bound(ax, metrics: list[dict]) -> None:
    """The physical bound dPE^2 / (n T) over the plans' durations, for the smallest lift among
    them (a bound for each of them), as a dashed curve."""
    lifts = [abs(m["potential_energy_change_J"]) for m in metrics if m.get("potential_energy_change_J") is not None]
    if not lifts or min(lifts) == 0:
        return
    dof = len(metrics[0]["peak_torque_Nm"])
    durations = np.geomspace(min(m["duration_s"] for m in metrics), max(m["duration_s"] for m in metrics))
    ax.plot(durations, min(lifts) ** 2 / (dof * durations), "k--", linewidth=1,
            label=f"bound ΔPE²/(nT), ΔPE = {min(lifts):.3g} J")


def _largest_gap(front: Front) -> float:
    return float(np.max(np.diff(front.coordinates[:, 0]))) if len(front) > 1 else float("nan")


def _quality_table(fronts: list[Front], reference: tuple[float, float]) -> list[str]:
    area = (reference[0] - min(f.coordinates[:, 0].min() for f in fronts if len(f))) * reference[1]
    lines = ["| front | points | T range (s) | largest T gap (s) | hypervolume | share of the box |",
             "|---|---|---|---|---|---|"]
    for front in fronts:
        if not len(front):
            lines.append(f"| {front.label} | 0 | – | – | 0 | 0 % |")
            continue
        volume = hypervolume(front.coordinates, reference)
        lines.append(f"| {front.label} | {len(front)} | {front.coordinates[0, 0]:.2f}–{front.coordinates[-1, 0]:.2f} "
                     f"| {_largest_gap(front):.2f} | {volume:.4g} | {volume / area:.1%} |")
    return [*lines, ""]


def _above(front: Front, reference: Front) -> np.ndarray:
    """How far each of ``front``'s points lies above ``reference`` at the same duration
    (log-log interpolation; points outside its durations are left out)."""
    T, f3 = reference.coordinates[:, 0], reference.coordinates[:, 1]
    inside = (front.coordinates[:, 0] >= T[0]) & (front.coordinates[:, 0] <= T[-1])
    expected = np.exp(np.interp(np.log(front.coordinates[inside, 0]), np.log(T), np.log(f3)))
    return front.coordinates[inside, 1] / expected - 1


def _weighted_against(fronts: list[Front], best: Front) -> list[str]:
    lines = []
    for front in fronts:
        if front.kind == "weighted":
            excess = _above(front, best)
            if excess.size:
                lines.append(f"- The {front.label} front's points lie {np.median(excess):.1%} (median) and "
                             f"{excess.max():.1%} (most) above the {best.label} front at the same durations.")
    return [*lines, ""] if lines else []


def _points_table(front: Front) -> list[str]:
    lines = [f"**{front.label}**", "", "| T (s) | f3 (W²s) | energy (J) | f3 / ΔPE bound | f3 / optimum | "
             "clearance (m) |", "|---|---|---|---|---|---|"]
    for p in front.points:
        m = p["metrics"]
        ratio = "–" if m.get("f3_over_bound") is None else f"{m['f3_over_bound']:.2f}"
        optimal = "–" if m.get("f3_over_optimal") is None else f"{m['f3_over_optimal']:.4f}"
        clearance = "–" if m.get("clearance_m") is None else f"{m['clearance_m']:.3f}"
        lines.append(f"| {p['duration_s']:.2f} | {m['power_sq_integral']:.4g} | {m['energy_J']:.4g} | {ratio} | "
                     f"{optimal} | {clearance} |")
    return [*lines, ""]


def _over_optimal(front: Front) -> np.ndarray:
    """(T, f3 / optimum) of the front's points that have an optimum beside them."""
    rows = [(p["duration_s"], p["metrics"]["f3_over_optimal"]) for p in front.points
            if p["metrics"].get("f3_over_optimal") is not None]
    return np.array(rows).reshape(-1, 2)


def _loss_section(scenario: str, fronts: list[Front], figures: Path, out_dir: Path) -> list[str]:
    """What the spline family loses against the optimum: a table per front, and the curve of
    f3 / optimum against the via points."""
    measured = [(f, ratios) for f in fronts if f.kind == "epsilon" and len(ratios := _over_optimal(f))]
    if not measured:
        return []
    lines = ["How far each ε-constraint front lies above the optimal-control optimum at its durations "
             "(f3 / optimum; 1 is the best any smooth motion does):", "",
             "| front | points | median | least | most | where most (T, s) |", "|---|---|---|---|---|---|"]
    for front, ratios in measured:
        worst = int(np.argmax(ratios[:, 1]))
        lines.append(f"| {front.label} | {len(ratios)} | {np.median(ratios[:, 1]):.4f} | {ratios[:, 1].min():.4f} | "
                     f"{ratios[worst, 1]:.4f} | {ratios[worst, 0]:.2f} |")
    lines.append("")
    if len({f.via_points for f, _ in measured}) > 1:
        picture = _via_points_figure(scenario, measured, figures / f"{scenario}-via-points.png")
        lines += [f"![f3 over the optimum against the via points]({picture.relative_to(out_dir)})", ""]
    return lines


def _via_points_figure(scenario: str, measured: list[tuple[Front, np.ndarray]], path: Path) -> Path:
    figure = Figure(figsize=(6.0, 4.0))
    ax = figure.add_subplot(1, 1, 1)
    by_optimizer: dict[str, list[tuple[int, np.ndarray]]] = defaultdict(list)
    for front, ratios in measured:
        by_optimizer[front.optimizer].append((front.via_points, ratios[:, 1]))
    for index, (optimizer, rows) in enumerate(sorted(by_optimizer.items())):
        rows.sort(key=lambda row: row[0])
        via = np.array([row[0] for row in rows])
        median = np.array([np.median(row[1]) for row in rows])
        spread = np.array([[m - row[1].min(), row[1].max() - m] for m, row in zip(median, rows, strict=True)]).T
        ax.errorbar(via + 0.08 * index, median, yerr=spread, marker="os"[index % 2], capsize=3, label=optimizer)
    ax.axhline(1.015, color="0.5", linestyle=":", linewidth=1, label="1.5 % above the optimum")
    ax.set_xlabel("via points m")
    ax.set_ylabel("f3 / optimal-control optimum\n(median; bars: least to most over the front)")
    ax.set_title(f"{scenario}: what the spline family loses")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path)


def trade_off(front: Front, reference_duration: float) -> str:
    """A paragraph reading the front for a user: what slowing down buys."""
    T, f3 = front.coordinates[:, 0], front.coordinates[:, 1]
    if len(front) < 3:
        return ""
    near = int(np.argmin(np.abs(np.log(T / reference_duration))))
    saved_to_ref = 1 - f3[near] / f3[0]
    saved_beyond = 1 - f3[-1] / f3[near]
    per_second = (1 - f3[1:] / f3[:-1]) / np.diff(T)
    exponent = -np.polyfit(np.log(T), np.log(f3), 1)[0]
    return (f"Along the {front.label} front, stretching the motion from {T[0]:.1f} s to {T[near]:.1f} s "
            f"saves {saved_to_ref:.0%} of f3, and going on to {T[-1]:.1f} s saves another {saved_beyond:.0%} "
            f"of what is left. One more second saves {per_second[0]:.0%} of f3 at {T[0]:.1f} s and "
            f"{per_second[-1]:.1%} at {T[-2]:.1f} s: f3 falls roughly as 1/T^{exponent:.2f}, as the bound's 1/T "
            f"would have it, so the power a plan costs is set by how long it may take.")


def front_section(results: list[dict], reference_durations: dict[str, float], figures: Path,
                  out_dir: Path) -> list[str]:
    """The report's lines on the fronts of ``results`` (empty without epsilon-constraint fronts)."""
    by_scenario = fronts_of(results)
    if not any(f.kind == "epsilon" for fronts in by_scenario.values() for f in fronts):
        return []
    lines = ["## Time against power: epsilon-constraint fronts", "",
             "Each ε-constraint point holds the duration T and minimises the same cost (power, with the obstacle, "
             "goal and limit terms); a weighted-sum point is one solve of the weight sweep. Only feasible plans, "
             "and of those only the non-dominated ones, are shown. The dashed curve is the physical bound "
             "f3 ≥ ΔPE²/(nT) (docs/problem.md): no motion between those configurations does better. Where the "
             "sweep asks for it, the solid curve is the optimal-control optimum of f3 at each duration (direct "
             "collocation with CasADi and IPOPT, `viapoint bound`): the least f3 of any twice-differentiable "
             "motion from the start to the goal, clear of the obstacles, a bound the splines approach from "
             "above.", ""]
    for scenario, fronts in by_scenario.items():
        fronts = sorted(fronts, key=lambda f: (f.kind != "epsilon", f.label))
        populated = [f for f in fronts if len(f)]
        if not populated:
            continue
        reference = _reference(populated)
        picture = _figure(scenario, fronts, figures / f"{scenario}-fronts.png", optimum_curve(results, scenario))
        lines += [f"### {scenario}", "", f"![fronts]({picture.relative_to(out_dir)})", "",
                  f"Hypervolume against the reference point (T, f3) = ({reference[0]:.3g} s, {reference[1]:.4g} W²s), "
                  f"{REFERENCE_MARGIN:g}× the largest T and f3 of the fronts below; the box runs from the shortest "
                  "T shown to the reference:", ""]
        lines += _quality_table(fronts, reference)
        epsilon = [f for f in populated if f.kind == "epsilon"]
        if epsilon:
            best = max(epsilon, key=lambda f: hypervolume(f.coordinates, reference))
            lines += [trade_off(best, reference_durations[scenario]), ""]
            lines += _weighted_against(populated, best)
            lines += _loss_section(scenario, epsilon, figures, out_dir)
        for front in epsilon:
            lines += _points_table(front)
    return lines
