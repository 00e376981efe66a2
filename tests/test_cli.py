"""The command line as a user runs it: a real subprocess, exit codes and messages."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viapoint.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_scenarios_lists_the_study_scenarios_with_initial_metrics():
    result = run_cli("scenarios", "--initial")
    assert result.returncode == 0, result.stderr
    assert "paper-two-link" in result.stdout and "paper-elbow" in result.stdout
    section = result.stdout.split("paper-two-link", 1)[1]
    printed = float(section.split("energy=", 1)[1].split(" J", 1)[0])
    assert printed == pytest.approx(_closed_form_initial_energy(), abs=0.006)


def _closed_form_initial_energy() -> float:
    """The two-link initial trajectory's energy, sum_i |u_i qd_i| integrated by trapezoids on the
    dense grid, with the torques of the arm's closed-form Lagrangian dynamics (not the hot path)."""
    from tests.env.test_dynamics import _two_link_torque
    from viapoint.env import Problem

    with Problem("paper-two-link") as problem:
        assert np.allclose(problem.scenario.gravity, (0.0, -9.81, 0.0))  # as the closed form has it
        motion = problem.spline(problem.initial_x).sample_uniform(problem.dense_samples)
    torques = np.array([_two_link_torque(*state) for state in zip(motion.q, motion.qd, motion.qdd, strict=True)])
    return float(np.trapezoid(np.abs(torques * motion.qd).sum(axis=1), motion.t))


def test_robots_lists_the_catalogue():
    result = run_cli("robots")
    assert result.returncode == 0
    for name in ("two-link-planar", "elbow-3r", "kuka-iiwa", "franka-panda"):
        assert name in result.stdout


def test_solve_writes_the_result_json_and_a_figure(tmp_path):
    out, plot = tmp_path / "result.json", tmp_path / "figure.png"
    result = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--optimizer", "cmaes",
                     "--budget", "600", "--seed", "4", "--out", str(out), "--plot", str(plot))
    assert result.returncode == 0, result.stderr
    assert "f3 = ∫Σ(u·q̇)²" in result.stdout and "verdict: " in result.stdout
    assert "optimisation took" in result.stdout.splitlines()[0]
    document = json.loads(out.read_text())
    for key in ("scenario", "variant", "optimizer", "seed", "status", "feasible", "violations", "objective",
                "initial_objective", "criteria", "scaled",
                "metrics", "initial_metrics", "trajectory", "samples", "evaluations", "wall_time_s",
                "history", "versions"):
        assert key in document, key
    assert document["optimizer"] == {"name": "cmaes", "options": {}}
    assert document["evaluations"] == 600 and document["seed"] == 4
    assert document["trajectory"]["boundary"] == "clamped"
    assert len(document["trajectory"]["knot_times"]) == 3  # start, one via point, end
    assert len(document["samples"]["torque"]) == 50
    for name in ("duration_s", "energy_J", "mean_power_W", "power_sq_integral", "peak_power_W",
                 "peak_torque_Nm", "peak_velocity_rad_s", "clearance_m", "collision", "ee_error_m",
                 "joint_limit_violation_rad", "criteria", "scaled", "dense_objective"):
        assert name in document["metrics"], name
    image = plt_image(plot)
    assert image.std() > 0.05  # not a blank canvas


def plt_image(path):
    from matplotlib.image import imread

    return imread(path)[..., :3]


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--scenario", "nowhere"], "unknown scenario"),
        (["--scenario", "paper-two-link", "--variant", "test9"], "variant"),
        (["--scenario", "paper-two-link", "--optimizer", "simplex"], "--optimizer"),
        (["--scenario", "paper-two-link", "--weights", "comfort=1"], "--weights"),
        (["--scenario", "paper-two-link", "--weights", "power"], "--weights"),
        (["--scenario", "paper-two-link", "--via-points", "-1"], "--via-points"),
        (["--scenario", "paper-two-link", "--samples", "2"], "--samples"),
        (["--scenario", "paper-two-link", "--seed", "-3"], "--seed"),
        (["--scenario", "paper-two-link", "--seed", "abc"], "--seed"),
        (["--scenario", "paper-two-link", "--optimizer", "cmaes", "--options", "popsize=0"],
         "--options: cmaes.popsize"),  # the option's flag, not --optimizer's
        (["--scenario", "paper-two-link", "--optimizer", "cmaes", "--options", "popsiz=8"],
         "--options: cmaes.popsiz: Extra inputs are not permitted"),
    ],
)
def test_solve_bad_arguments_exit_2_with_one_line(args, flag):
    assert_usage_error(run_cli("solve", *args), flag)


def assert_usage_error(result: subprocess.CompletedProcess, text: str) -> None:
    """Exit status 2 and one line on stderr that says ``text``."""
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert text in lines[0]


def test_optimizers_lists_every_method_with_its_options():
    result = run_cli("optimizers")
    assert result.returncode == 0
    for name in ("cmaes-bfgs", "bfgs", "lbfgsb", "cmaes", "nelder-mead", "random"):
        assert name in result.stdout
    assert "popsize=None" in result.stdout and "warm_start=True" in result.stdout


def test_an_infeasible_plan_says_so_and_still_exits_0(tmp_path):
    """No via point: the straight joint motion cannot pass the obstacle. Finished is not feasible."""
    out = tmp_path / "r.json"
    result = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--via-points", "0",
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "verdict: infeasible: collision (clearance -0.0" in result.stdout
    document = json.loads(out.read_text())
    assert document["status"] == "succeeded" and document["feasible"] is False
    assert document["violations"] == ["collision"]
    assert f"  ended: {document['message']}" in result.stdout  # the method's own word
    # the default optimiser ended infeasible: more budget or a via point is what is left to try
    assert f"try: --budget {2 * document['evaluations']} or --via-points 1" in result.stdout
    local = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--via-points", "0",
                    "--optimizer", "bfgs")
    assert "try: --optimizer cmaes-bfgs (a global search" in local.stdout


def test_the_printed_objective_is_the_one_minimised_and_never_worse_than_the_start(tmp_path):
    out = tmp_path / "r.json"
    result = run_cli("solve", "--scenario", "paper-two-link", "--variant", "test2", "--samples", "5",
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    document = json.loads(out.read_text())
    assert document["objective"] <= document["initial_objective"]
    row = next(line for line in result.stdout.splitlines() if line.strip().startswith("objective f (N = 5)"))
    assert f"{document['initial_objective']:.6g}" in row and f"{document['objective']:.6g}" in row


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--plot", "figure.txt"], "--plot: must end in .png"),
        (["--out", "/nonexistent/folder/r.json"], "--out: folder '/nonexistent/folder' does not exist"),
    ],
)
def test_output_paths_are_checked_before_any_work(args, message):
    result = run_cli("solve", "--scenario", "paper-two-link", "--optimizer", "cmaes", *args, timeout=60)
    assert result.returncode == 2 and message in result.stderr
    assert "evaluations" not in result.stdout  # refused before the optimisation ran


def test_a_closed_pipe_ends_quietly():
    """Like `viapoint solve ... | head -1` where head is gone before the summary comes."""
    process = subprocess.Popen([sys.executable, "-m", "viapoint.cli", "solve", "--scenario", "paper-two-link",
                                "--variant", "test2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # the reader is gone before anything is written
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == 0
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr


def test_the_progress_line_names_a_preparatory_stage_and_its_share():
    from viapoint.cli import progress_line
    from viapoint.optimizers import Progress

    warm = Progress(3, 56, 780.0, {}, "warm start (obstacle-free)", 0.4, 1.30145)
    line = progress_line(warm, 5000)
    assert "evaluations     56/5000" in line and "best 780" in line
    assert line.endswith("[warm start (obstacle-free): 40% of the budget, best 1.30145]")
    assert "[" not in progress_line(Progress(9, 900, 2.5), 5000)  # the main stage reports the run's best alone


def test_solve_says_where_its_time_went():
    result = run_cli("solve", "--scenario", "paper-elbow", "--variant", "test2", "--optimizer", "bfgs")
    assert result.returncode == 0, result.stderr
    line = result.stdout.splitlines()[-1]
    assert line.startswith("  time: start-up ")
    parts = dict(re.findall(r"([a-z-]+) (\d+\.\d+) s", line))
    assert set(parts) == {"start-up", "set-up", "optimisation", "result", "output"}
    total = float(line.rsplit("; ", 1)[1].split(" s since")[0])
    assert sum(map(float, parts.values())) <= total + 0.02  # the parts are of the whole, which they nearly fill
    assert float(parts["optimisation"]) == pytest.approx(float(result.stdout.split("optimisation took ")[1][:4]),
                                                         abs=0.006)


def test_the_optimisers_load_pycma_without_its_plotting_and_statistics():
    """``import cma`` pulls in pyplot and scipy.stats (1.2 s); viapoint's does not, and both still import after."""
    code = ("import sys; import viapoint.optimizers as o; from viapoint.optimizers.pycma import cma; "
            "assert callable(cma.CMAEvolutionStrategy); "
            "print(sorted(m for m in ('matplotlib', 'matplotlib.pyplot', 'scipy.stats') if m in sys.modules)); "
            "import matplotlib.pyplot, scipy.stats; print(callable(matplotlib.pyplot.figure))")
    assert _printed_by(code) == ["[]", "True"]


def test_retiming_loads_toppra_without_pyplot():
    """toppra imports pyplot at load (0.7 s) for its plots: a retiming runs without it, and the
    module toppra holds is the real pyplot once something uses it."""
    code = ("import sys, numpy as np; from viapoint.env.motion.retime import retime; "
            "r = retime(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), velocity=np.array([1.0])); "
            "print(round(r.duration_s, 2), 'matplotlib.pyplot' in sys.modules); "
            "import toppra.algorithm.algorithm as a; print(callable(a.plt.figure))")
    assert _printed_by(code) == ["1.0", "False", "True"]


def _printed_by(code: str) -> list[str]:
    """The words a fresh interpreter prints running ``code`` (what it imports is its own)."""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def test_bound_prints_and_writes_the_optimal_control_optimum(tmp_path):
    out = tmp_path / "bound.json"
    result = run_cli("bound", "--scenario", "paper-two-link", "--duration", "6,12", "--intervals", "40",
                     "--starts", "1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("T = ")]
    assert [line.split(" s:")[0] for line in lines] == ["T = 6", "T = 12"]
    bounds = json.loads(out.read_text())["bounds"]
    assert [b["duration_s"] for b in bounds] == [6.0, 12.0]
    for bound in bounds:
        assert 0 < bound["f3_optimal_control"] < bound["f3_fine"] < bound["f3_coarse"]
    assert bounds[1]["f3_optimal_control"] < bounds[0]["f3_optimal_control"]  # more time, less power


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--scenario", "paper-two-link", "--duration", "nan"], "--duration"),
        (["--scenario", "paper-two-link", "--duration", "5,x"], "--duration"),
        (["--scenario", "paper-two-link", "--duration", "-1"], "--duration"),
        (["--scenario", "paper-two-link", "--duration", "5", "--intervals", "7"], "--intervals"),
        (["--scenario", "paper-two-link", "--duration", "5", "--starts", "0"], "--starts"),
        (["--scenario", "panda-table", "--duration", "1"], "obstacles must be points or spheres"),
    ],
)
def test_bound_bad_arguments_exit_2_with_one_line(args, flag):
    assert_usage_error(run_cli("bound", *args), flag)
