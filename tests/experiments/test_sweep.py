"""Sweeps end to end through the CLI: tables, report, figures, resume, bad configs."""

from __future__ import annotations

import csv
import hashlib
import json

import pytest
import yaml
from matplotlib.image import imread

from tests.test_cli import run_cli
from viapoint.experiments.config import ConfigError, load_config, parse_config

TINY = {
    "name": "tiny",
    "description": "two jobs with a small budget",
    "scenarios": ["paper-two-link"],
    "variants": [{"name": "test2"}],
    "optimizers": [{"name": "bfgs"}, {"name": "cmaes", "options": {"popsize": 6}}],
    "seeds": 1,
    "budget": 150,
}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    config = folder / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    out = folder / "out"
    result = run_cli("sweep", str(config), "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stderr
    return config, out, result


def test_tiny_sweep_writes_tables_report_and_figures(tiny_run):
    _, out, result = tiny_run
    assert "report:" in result.stdout
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert {r["optimizer"] for r in rows} == {"bfgs", "cmaes"}
    assert all(0 < int(r["evaluations"]) <= 150 for r in rows)  # the budget holds
    documents = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(documents) == 2 and all("initial_metrics" in d for d in documents)
    report = (out / "report.md").read_text()
    assert "| duration (s) |" in report
    assert "study: time / power" not in report  # only with compare_with: study
    motion = out / "figures" / "paper-two-link-motion.gif"
    assert motion.read_bytes()[:6] == b"GIF89a" and motion.name in report
    figures = sorted((out / "figures").glob("*.png"))
    assert figures
    for figure in figures:
        assert imread(figure)[..., :3].std() > 0.05, figure
        assert figure.name in report
    # the two-link arm's generated URDF, once, named by the hash its results give
    robot = documents[0]["provenance"]["robot"]
    kept = sorted((out / "robots").iterdir())
    assert robot["name"] == "two-link-planar"
    assert [p.name for p in kept] == [f"two-link-planar-{robot['urdf_sha256'][:16]}.urdf"]
    assert hashlib.sha256(kept[0].read_bytes()).hexdigest() == robot["urdf_sha256"]


def test_resume_recomputes_only_missing_jobs(tiny_run):
    config, out, _ = tiny_run
    jobs = sorted((out / "jobs").glob("*.json"))
    kept, removed = jobs
    kept_before = kept.read_text()
    stamp = kept.stat().st_mtime_ns
    removed.unlink()
    result = run_cli("sweep", str(config), "--out", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("[") == 1  # one job ran
    assert removed.is_file()
    assert kept.stat().st_mtime_ns == stamp and kept.read_text() == kept_before


def _broken(**changes) -> dict:
    data = json.loads(json.dumps(TINY))
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"optimizers": [{"name": "annealing"}]}, "optimizers.0.name"),
        ({"scenarios": ["atlantis"]}, "scenarios"),
        ({"seeds": -2}, "seeds"),
        ({"variants": [{"name": "v", "weights": {"comfort": 1}}]}, "variants.0.weights"),
        ({"variants": [{"name": "test7"}]}, "test7"),
        ({"budget": 0}, "budget"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_invalid_configs_name_the_field(changes, field):
    with pytest.raises(ConfigError, match=field):
        parse_config(_broken(**changes))


def test_invalid_config_through_the_cli_exits_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_broken(seeds=-1)))
    result = run_cli("sweep", str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "field 'seeds'" in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_shipped_configs_are_valid():
    sizes = {}
    for name in ("paper", "pareto", "iiwa", "panda"):
        sizes[name] = len(load_config(f"experiments/{name}.yaml").jobs())
    # BFGS is deterministic: one run per variant; CMA-ES and cmaes-bfgs run every seed.
    assert sizes["paper"] == 2 * 4 * (1 + 3 + 3)
    # scenarios x ((weights + two fronts) x optimisers + two BFGS-only fronts + the optimal control)
    assert sizes["pareto"] == 2 * ((7 + 2) * 2 + 2 + 1)


def test_weight_lists_expand_into_variants():
    config = parse_config(_broken(variants=[{"name": "w", "weights": {"time": 1, "power": [0.5, 2]}}]))
    labels = [job.request.label for job in config.jobs() if job.request.optimizer.name == "bfgs"]
    assert labels == ["w-power0.5", "w-power2"]


FRONT = {
    "name": "front",
    "scenarios": ["paper-two-link"],
    "variants": [
        {"name": "sum", "weights": {"obstacle": 0.001, "time": 1, "position": 1, "power": [0.3, 3]}},
        {"name": "eps", "weights": {"obstacle": 0.001, "time": 0, "position": 1, "power": 1},
         "front": {"points": 3, "restarts": 0}},
    ],
    "optimizers": [{"name": "bfgs"}],
    "budget": 300,
}


def test_a_front_sweep_writes_the_fronts_table_and_report(tmp_path):
    config = tmp_path / "front.yaml"
    config.write_text(yaml.safe_dump(FRONT))
    out = tmp_path / "out"
    result = run_cli("sweep", str(config), "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader((out / "fronts.csv").open()))
    assert [float(r["duration_s"]) for r in rows] == pytest.approx([5.0, 10.0, 20.0])  # 0.5, 1, 2 x T_ref
    assert all(r["feasible"] == "True" and float(r["f3_over_bound"]) > 1 for r in rows)
    assert len(list(csv.DictReader((out / "results.csv").open()))) == 2  # the weighted-sum solves
    report = (out / "report.md").read_text()
    assert "epsilon-constraint fronts" in report and "hypervolume" in report
    assert "| ε-constraint, 1 via · bfgs | 3 |" in report
    figure = out / "figures" / "paper-two-link-fronts.png"
    assert imread(figure)[..., :3].std() > 0.05 and figure.name in report


@pytest.mark.slow  # ~16 s: a front sweep with its collocation job
def test_the_optimum_is_solved_once_and_set_beside_every_front_point(tmp_path):
    """Two fronts ask for it: one collocation job, and each point's f3 / optimum is its own f3
    over the bound's value at its duration."""
    eps = FRONT["variants"][1]
    front = eps["front"] | {"optimal_control": {"intervals": 16, "starts": 1}}
    config = FRONT | {"variants": [eps | {"front": front},
                                   eps | {"name": "eps2", "via_points": 3, "front": front | {"seeded_from": 1}}]}
    assert [job.kind for job in parse_config(config).jobs()] == ["bound", "front", "front"]
    (tmp_path / "front.yaml").write_text(yaml.safe_dump(config))
    out = tmp_path / "out"
    result = run_cli("sweep", str(tmp_path / "front.yaml"), "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stderr
    bound = [json.loads(p.read_text()) for p in (out / "jobs").glob("*optimal-control*.json")]
    assert len(bound) == 1 and bound[0]["kind"] == "bound"
    optimum = {p["duration_s"]: p["f3_optimal_control"] for p in bound[0]["points"]}
    rows = list(csv.DictReader((out / "fronts.csv").open()))
    assert len(rows) == 6 and {r["via_points"] for r in rows} == {"1", "3"}
    for row in rows:
        expected = next(v for t, v in optimum.items() if t == pytest.approx(float(row["duration_s"]), rel=1e-9))
        assert float(row["f3_optimal_control"]) == expected
        assert float(row["f3_over_optimal"]) == pytest.approx(float(row["power_sq_integral"]) / expected)
        assert float(row["f3_over_optimal"]) > 0.95  # a bound, up to 16 intervals' error
    report = (out / "report.md").read_text()
    assert "optimal-control optimum" in report and "f3 / optimum" in report
    assert (out / "figures" / "paper-two-link-via-points.png").is_file()
    assert "optimal control at 3 durations: f3 >= " in result.stderr


def test_a_variant_runs_its_own_optimisers():
    eps = FRONT["variants"][1] | {"optimizers": [{"name": "nelder-mead"}]}
    config = parse_config(FRONT | {"optimizers": [{"name": "bfgs"}, {"name": "cmaes"}], "variants": [eps]})
    assert [job.request.optimizer.name for job in config.jobs()] == ["nelder-mead"]
    assert config.job_count() == 1


@pytest.mark.parametrize(
    ("variant", "message"),
    [
        ({"name": "e", "weights": {"power": 1}, "via_points": 2, "front": {"seeded_from": 2}}, "seeded_from"),
        ({"name": "e", "weights": {"power": 1}, "front": {"optimal_control": {"intervals": 15}}}, "even"),
        ({"name": "e", "weights": {"power": 1}, "optimizers": []}, "optimizers"),
        ({"name": "e", "front": {"points": 3}}, "needs the weights"),
        ({"name": "e", "weights": {"power": [1, 2]}, "front": {}}, "'power' is a list"),
        ({"name": "e", "weights": {"power": 1}, "front": {"points": 1}}, "points"),
        ({"name": "e", "weights": {"power": 1}, "front": {"longest": 0.2}}, "not above the shortest"),
    ],
)
def test_bad_front_variants_name_the_field(variant, message):
    with pytest.raises(ConfigError, match=message):
        parse_config(_broken(variants=[variant]))


def test_a_service_refuses_front_sweeps():
    with pytest.raises(ConfigError, match="front"):
        parse_config(FRONT, shipped_only=True)


def test_scenarios_with_different_variants_share_a_sweep():
    """A variant may name the scenarios it runs on: the study arm's test1 and the iiwa's avoid in
    one sweep, each only where it exists; a variant on a scenario outside the sweep, or a
    scenario no variant runs on, is refused naming it."""
    mixed = {"name": "mixed", "scenarios": ["paper-two-link", "iiwa-reach"],
             "variants": [{"name": "test1", "scenarios": ["paper-two-link"]},
                          {"name": "avoid", "scenarios": ["iiwa-reach"]},
                          {"name": "w", "weights": {"time": 1, "power": 1}}],
             "optimizers": [{"name": "bfgs"}], "budget": 10}
    config = parse_config(mixed)
    problems = sorted((job.request.scenario, job.request.label) for job in config.jobs())
    assert problems == [("iiwa-reach", "avoid"), ("iiwa-reach", "w"), ("paper-two-link", "test1"),
                        ("paper-two-link", "w")]
    assert config.job_count() == len(config.jobs())
    with pytest.raises(ConfigError, match="variant 'avoid' gives no weights and is not a variant of 'paper-two-link'"):
        parse_config(mixed | {"variants": [{"name": "avoid"}]})
    with pytest.raises(ConfigError, match="'panda-shelf' is not one of the sweep's scenarios"):
        parse_config(mixed | {"variants": [{"name": "avoid", "scenarios": ["panda-shelf"]}]})
    with pytest.raises(ConfigError, match="scenario 'iiwa-reach': no variant runs on it"):
        parse_config(mixed | {"variants": [{"name": "test1", "scenarios": ["paper-two-link"]}]})
