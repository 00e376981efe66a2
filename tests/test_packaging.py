"""What a user installs: one import package, the gym ids from a bare interpreter, the examples."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_installs_one_top_level_package(tmp_path):
    source = tmp_path / "source"  # a copy, so that the build leaves nothing in the checkout
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".venv", ".git", "build", "results", "*.egg-info",
                                                                "__pycache__", ".pytest_cache", ".ruff_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(source)],
                   check=True, capture_output=True, timeout=300)
    wheel = next(tmp_path.glob("viapoint-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}
    assert top == {"viapoint"}
    for module in ("viapoint/env/problem/problem.py", "viapoint/env/core/evaluate.py",
                   "viapoint/env/scenarios/paper-elbow.yaml", "viapoint/optimizers/registry.py",
                   "viapoint/service/app.py", "viapoint/experiments/paper.yaml"):
        assert module in names, module


def test_gym_make_works_from_a_bare_interpreter(tmp_path):
    code = ("import gymnasium as gym; e = gym.make('viapoint:viapoint/TwoLinkPlanar-v0'); "
            "print(e.unwrapped.spec.id)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "viapoint/TwoLinkPlanar-v0"


@pytest.mark.slow  # ~12 s: the README's Nevergrad example end to end
def test_nevergrad_through_the_gym_api_ends_feasible():
    import nevergrad  # noqa: F401  (part of the dev extra `make test` installs: absent is a failure, not a skip)

    result = subprocess.run([sys.executable, str(ROOT / "examples" / "env_nevergrad.py")], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "feasible True" in result.stdout
