"""The command line as a user runs it: a real subprocess, exit codes and messages."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viapoint.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_scenarios_lists_the_study_scenarios_with_initial_metrics():
    result = run_cli("scenarios", "--initial")
    assert result.returncode == 0, result.stderr
    assert "paper-two-link" in result.stdout and "paper-elbow" in result.stdout
    assert "energy=205.02 J" in result.stdout  # DESIGN §3: the two-link initial trajectory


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
    assert "f3 = ∫Σ(u·q̇)²" in result.stdout and "collision:" in result.stdout
    document = json.loads(out.read_text())
    for key in ("scenario", "variant", "optimizer", "seed", "status", "objective", "criteria", "scaled",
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
                 "joint_limit_violation_rad", "criteria", "scaled", "objective"):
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
        (["--scenario", "paper-two-link", "--optimizer", "cmaes", "--options", "popsize=0"], "popsize"),
    ],
)
def test_solve_bad_arguments_exit_2_with_one_line(args, flag):
    result = run_cli("solve", *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert flag in lines[0]


def test_optimizers_lists_every_method_with_its_options():
    result = run_cli("optimizers")
    assert result.returncode == 0
    for name in ("bfgs", "lbfgsb", "cmaes", "nelder-mead", "random"):
        assert name in result.stdout
    assert "popsize=None" in result.stdout and "warm_start=True" in result.stdout
