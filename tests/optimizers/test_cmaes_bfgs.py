"""``cmaes-bfgs``, the default optimiser: global search, exact-gradient polish, feasibility kept."""

from __future__ import annotations

import numpy as np
import pytest

from viapoint.env import Problem
from viapoint.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS, OptimizerChoice, SolveRequest, minimize
from viapoint.optimizers.hybrid import MOVE_MINIMUM
from viapoint.optimizers.objective import Objective
from viapoint.optimizers.registry import WARM_STAGE


def test_it_is_the_default_of_the_api_the_cli_and_the_service():
    from viapoint import cli
    from viapoint.cli import build_parser
    from viapoint.service.routes.catalogue import optimizers

    assert DEFAULT_OPTIMIZER == "cmaes-bfgs" == cli.DEFAULT_OPTIMIZER
    assert OptimizerChoice().name == DEFAULT_OPTIMIZER
    assert SolveRequest(scenario="paper-elbow").optimizer.name == DEFAULT_OPTIMIZER
    solve = build_parser()._subparsers._group_actions[0].choices["solve"]
    assert f"{DEFAULT_OPTIMIZER} (the default)" in solve.format_help().replace("\n", " ").replace("  ", " ")
    assert [info.name for info in optimizers() if info.default] == [DEFAULT_OPTIMIZER]


@pytest.fixture(scope="module")
def shelf_avoid():
    with Problem("panda-shelf", variant="avoid") as problem:
        yield problem


def _verdict(problem: Problem, x: np.ndarray):
    return problem.judge(problem.report(x), problem.evaluate(x))


@pytest.fixture(scope="module")
def bfgs_alone(shelf_avoid):
    return minimize(shelf_avoid, "bfgs", options={"global_move": False})


def test_where_bfgs_alone_ends_in_a_collision_it_ends_feasible_and_cheaper(shelf_avoid, bfgs_alone):
    """panda-shelf avoid: BFGS from the initial trajectory converges in the collision basin of
    the obstacle-free route; the search finds the routes around, the polish ends on one, the
    same for the same seed."""
    alone = bfgs_alone
    assert "collision" in _verdict(shelf_avoid, alone.x).violations
    first, again = (minimize(shelf_avoid, "cmaes-bfgs", seed=0) for _ in range(2))
    np.testing.assert_array_equal(first.x, again.x)
    assert first.history == again.history
    assert _verdict(shelf_avoid, first.x).feasible
    assert first.objective < alone.objective / 100
    assert first.status == "converged" and "round(s) of search and polish" in first.message


def test_bfgs_ending_in_a_collision_with_budget_left_makes_a_global_move(shelf_avoid, bfgs_alone):
    """The same BFGS run with its global move (the default) goes on from where it ended, and
    ends feasible on the budget it had left; the message says what happened."""
    assert "collision" in _verdict(shelf_avoid, bfgs_alone.x).violations
    assert bfgs_alone.evaluations + MOVE_MINIMUM <= OPTIMIZERS["bfgs"].default_budget  # budget was left
    moved = minimize(shelf_avoid, "bfgs")
    assert moved.history[: len(bfgs_alone.history)] == bfgs_alone.history  # the same run up to its end
    assert "the plan was infeasible, so a global move (cmaes-bfgs from there)" in moved.message
    assert moved.message.startswith(bfgs_alone.message)
    assert _verdict(shelf_avoid, moved.x).feasible and moved.objective < bfgs_alone.objective / 100
    assert moved.evaluations <= OPTIMIZERS["bfgs"].default_budget


def test_a_feasible_plan_is_preferred_to_a_cheaper_infeasible_one():
    """With the obstacle term off, the best plan runs through the obstacles and is cheaper
    than a plan around them; ``settle_on`` makes the feasible plan the answer, once, and
    only while the best is infeasible."""
    with Problem("paper-two-link", variant="test1", weights={"obstacle": 0.0}) as free, \
            Problem("paper-two-link", variant="test1") as full:
        around = full.layout.encode(minimize(full, "bfgs").x)
        start = minimize(free, "bfgs").z
        objective = Objective(free, budget=100)
        cheap = objective(start)
        assert objective.best_violations() == ["collision"]
        assert objective.settle_on(around)
        assert not objective.best_violations()
        np.testing.assert_array_equal(objective.best_z, around)
        assert objective.best_objective > cheap
        assert objective.history[-1] == [objective.evaluations, objective.best_objective]
        assert not objective.settle_on(start)  # infeasible, and the best is feasible now
        np.testing.assert_array_equal(objective.best_z, around)


def test_a_plan_that_misses_the_goal_is_restored_onto_another_solution_of_it():
    """With the final configuration free, a plan ending halfway to the goal (and through the
    shelf) is infeasible; the restoration moves its end onto the nearest collision-free
    inverse-kinematics solution of the goal and polishes: the answer passes the verdict and its
    tool point is on the goal by forward kinematics."""
    from viapoint.optimizers.hybrid import CMAESBFGSOptions
    from viapoint.optimizers.restoration import restore

    with Problem("panda-shelf", variant="balanced", final="free") as problem:
        x = problem.initial_x.copy()
        x[-problem.dof:] = 0.5 * (problem.start + x[-problem.dof:])
        objective = Objective(problem, 2000)
        objective(problem.layout.encode(x))
        assert {"goal", "collision"} <= set(objective.best_violations())
        message = restore(objective, CMAESBFGSOptions(), 0)
        assert "restored the goal" in message and objective.best_violations() == []
        restored = problem.layout.decode(objective.best_z)
        assert _verdict(problem, restored).feasible
        assert np.linalg.norm(problem.end_effector(restored[-problem.dof:]) - problem.goal) < 1e-4
        assert objective.evaluations <= 2000


def _restored_from(problem: Problem, x: np.ndarray, violation: str) -> tuple[str, np.ndarray, Objective]:
    """The restoration of a run whose only point is design x, which breaks ``violation`` alone:
    its message, the plan it settled on (feasible, checked) and the run's objective."""
    from viapoint.optimizers.hybrid import CMAESBFGSOptions
    from viapoint.optimizers.restoration import restore

    objective = Objective(problem, 100)
    objective(problem.layout.encode(x))
    assert objective.best_violations() == [violation]
    message = restore(objective, CMAESBFGSOptions(), 0)
    assert objective.best_violations() == []
    settled = problem.layout.decode(objective.best_z)
    assert _verdict(problem, settled).feasible
    return message, settled, objective


def test_a_plan_past_a_rate_limit_only_is_settled_on_the_same_path_run_slower():
    """The initial plan of a velocity-limited arm (its obstacles taken away), sped up until its
    fastest joint runs 0.05 % past its limit, breaks that limit alone; the restoration settles on
    the same design run the least of its slow-downs slower: within the limits, its path and joint
    values unchanged."""
    from viapoint.env import load_scenario
    from viapoint.optimizers.restoration import SLOW_DOWNS

    clear = load_scenario("paper-two-link").model_copy(update={"obstacles": []})
    with Problem(clear, variant="test1-limits") as problem:
        x = problem.initial_x
        peak = problem.report(x).metrics["peak_velocity_rad_s"] / problem.actuator_limits["velocity"]
        duration = problem.layout.split(x)[2] * float(np.max(peak)) / 1.0005
        fast = problem.layout.retimed(x, duration)
        message, settled, _ = _restored_from(problem, fast, "velocity_limit")
        assert "slower, within the limits" in message
        stretch = problem.layout.split(settled)[2] / duration
        assert 1.0005 <= stretch <= float(SLOW_DOWNS[np.searchsorted(SLOW_DOWNS, 1.0005)]) + 1e-12
        np.testing.assert_allclose(problem.layout.retimed(settled, duration), fast, atol=1e-9)


@pytest.mark.slow  # ~20 s: two runs on a MotionBenchMaker problem
def test_where_the_search_ends_in_a_collision_a_planned_route_makes_the_plan_feasible():
    """MotionBenchMaker table_pick 15: the first search ends reaching through the table, and
    without a route every polish stays in that collision. With it (the default) the first
    polish starts from a route RRT-Connect plans to a clear solution of the goal, and the plan
    ends feasible and cheaper."""
    from viapoint.experiments.suite import instances, load_suite

    name = "mbm-table-pick/table_pick_panda/balanced/15"
    with next(i for i in instances(load_suite("mbm")) if i.name == name).problem() as problem:
        alone = minimize(problem, "cmaes-bfgs", budget=4000, seed=0, options={"route": False})
        routed = minimize(problem, "cmaes-bfgs", budget=4000, seed=0)
        assert "collision" in _verdict(problem, alone.x).violations
        assert _verdict(problem, routed.x).feasible
        assert routed.objective < alone.objective
        assert "the first polish started from a planned route (RRT-Connect in" in routed.message


def test_a_plan_poking_past_a_joint_limit_between_its_knots_is_settled_on_its_vias_pulled_in():
    """A via point placed so that the spline's bulge passes the shoulder's limit by 30–60 µrad
    (the limit penalty's slack, not a route past the limit) breaks that limit alone; the
    restoration settles on the same plan with its via points moved in by a few times that, which
    passes the verdict, in a few evaluations."""
    from viapoint.env import load_scenario
    from viapoint.optimizers.restoration import PULLS

    clear = load_scenario("paper-two-link").model_copy(update={"obstacles": []})
    with Problem(clear, variant="test1") as problem:
        times, vias, duration, final = problem.layout.split(problem.initial_x)
        high = problem.limits[0, 1]

        def poking(value: float) -> tuple[np.ndarray, float]:
            moved = vias.copy()
            moved[:, 0] = value
            x = problem.layout.join(times, moved, duration, final)
            return x, float(problem.report(x).metrics["joint_limit_violation_rad"])

        low, top = vias[0, 0], high  # the excess grows with the via's value: bisect for ~45 µrad
        for _ in range(60):
            middle = 0.5 * (low + top)
            low, top = (middle, top) if poking(middle)[1] < 4.5e-5 else (low, middle)
        x, excess = poking(top)
        assert 3e-5 < excess < 6e-5
        message, settled, objective = _restored_from(problem, x, "joint_limit")
        assert "via points" in message
        _, settled_vias, settled_duration, _ = problem.layout.split(settled)
        shift = np.abs(settled_vias - problem.layout.split(x)[1])
        assert 0 < shift.max() <= PULLS[-1] * excess + 1e-15 and objective.evaluations <= 1 + len(PULLS)
        assert settled_duration == duration


@pytest.mark.slow  # ~30 s: two runs on a MotionBenchMaker problem
def test_where_the_search_ends_in_a_collision_and_no_route_is_found_the_restoration_keeps_twice_its_reserve(
        monkeypatch):
    """MotionBenchMaker cage 2: the first search ends in collision and no route is found in
    4,000 extensions, a scene where restoring is most needed and costs most.  The rounds end
    where twice the reserve begins and the restoration starts there; with the factor at 1, where
    the usual reserve begins (the same run up to then: the same reserve)."""
    from viapoint.experiments.suite import instances, load_suite
    from viapoint.optimizers import hybrid

    starts, restore = [], hybrid.restore

    def recorded(objective, options, seed):
        starts.append((objective.evaluations, objective.budget, objective.best_violations()))
        return restore(objective, options, seed)

    monkeypatch.setattr(hybrid, "restore", recorded)
    name = "mbm-cage/cage_panda/balanced/2"
    # without the branch restart: with it this run ends feasible, no restoration needed (cage 2 is solved)
    options = {"branches": 0}
    with next(i for i in instances(load_suite("mbm")) if i.name == name).problem() as problem:
        doubled = minimize(problem, "cmaes-bfgs", budget=4000, seed=0, options=options)
        monkeypatch.setattr(hybrid, "HARD_RESERVE_FACTOR", 1)
        usual = minimize(problem, "cmaes-bfgs", budget=4000, seed=0, options=options)
    (at_doubled, total, before), (at_usual, _, _) = starts
    assert "collision" in before and "planned route" not in doubled.message + usual.message
    reserve = total - at_usual  # the rounds spend their budget to within one gradient (3 evaluations)
    assert 0.05 * total < reserve <= 0.15 * total + 3  # a share of what the warm start left
    assert abs((total - at_doubled) - 2 * reserve) <= 6


def test_the_first_rounds_second_restart_starts_from_the_goals_next_ik_solution(monkeypatch):
    """The first round's restarts start from the run's start, then from the study's plan to the
    goal's next IK solution (``branches: 1``), then from the start again; later rounds from
    the best plan so far.  With ``branches: 0`` every first-round restart starts from the start."""
    import viapoint.optimizers.hybrid as hybrid

    origins = []
    strategy = hybrid.cma.CMAEvolutionStrategy

    def recorded(x0, sigma, options):
        origins.append(np.sin(np.asarray(x0)))
        return strategy(x0, sigma, options)

    monkeypatch.setattr(hybrid.cma, "CMAEvolutionStrategy", recorded)
    with Problem("iiwa-reach", variant="balanced") as problem:
        other = problem.layout.encode(problem.initial_designs[1])
        for branches in (1, 0):
            origins.clear()
            minimize(problem, "cmaes-bfgs", seed=0, budget=1500, options={"branches": branches, "warm_start": False})
            start = problem.layout.encode(problem.initial_x)
            assert len(origins) >= 3
            np.testing.assert_allclose(origins[0], start, atol=1e-12)
            np.testing.assert_allclose(origins[1], other if branches else start, atol=1e-12)
            np.testing.assert_allclose(origins[2], start, atol=1e-12)
        problem.hold_duration(3.0)  # the branch's plan (over T_ref, 4 s) runs in the held duration
        origins.clear()
        held = minimize(problem, "cmaes-bfgs", seed=0, budget=600, options={"warm_start": False},
                        x0=problem.layout.retimed(problem.initial_x, 3.0))
        assert problem.layout.split(held.x)[2] == 3.0
        np.testing.assert_allclose(problem.layout.decode(origins[1])[problem.layout.via_points * (problem.dof + 1)],
                                   3.0, rtol=1e-12)


def test_without_the_search_only_the_start_is_polished():
    """``search: false`` (the ramp knots' polish): BFGS from the start and nothing else, so far
    fewer evaluations than the search and polish, and never worse than the start."""
    with Problem("paper-elbow", variant="test2") as problem:
        start = problem.evaluate(problem.initial_x).objective
        polished = minimize(problem, "cmaes-bfgs", seed=0, options={"search": False, "warm_start": False})
        searched = minimize(problem, "cmaes-bfgs", seed=0, options={"warm_start": False})
        assert polished.objective < start
        assert polished.evaluations < searched.evaluations / 3
        assert "after 1 round(s)" in polished.message


def test_its_warm_start_takes_its_own_share_of_the_budget(two_link):
    """cmaes-bfgs's obstacle-free stage takes 5 % of the budget (the other methods' 40 % left
    its polish short: README, "cmaes-bfgs's shares"); the main stage starts right after it."""
    seen = []
    minimize(two_link, "cmaes-bfgs", budget=2000, seed=0, callback=seen.append)
    warm = [p for p in seen if p.stage == WARM_STAGE]
    main = [p for p in seen if p.stage != WARM_STAGE]
    assert warm and main and {p.stage_share for p in warm} == {0.05}
    assert max(p.evaluations for p in warm) <= 1 + 100 < main[0].evaluations


def test_where_the_rounds_end_feasible_the_reserve_is_spent_on_one_more_polish():
    """The restoration's reserve, unneeded on a feasible plan, polishes the best plan once more:
    the same run up to there (one seed), then more evaluations and a cost no higher."""
    with Problem("paper-elbow", variant="test2") as problem:
        kept = minimize(problem, "cmaes-bfgs", seed=0, options={"polish_reserve": False})
        spent = minimize(problem, "cmaes-bfgs", seed=0)
        assert kept.evaluations < spent.evaluations and "reserve" not in kept.message
        assert spent.objective <= kept.objective and "; the reserve polished: " in spent.message
        for result in (kept, spent):
            assert problem.judge(problem.report(result.x), problem.evaluate(result.x)).feasible


def test_a_reserve_polish_ending_on_an_infeasible_plan_settles_on_the_feasible_one(monkeypatch):
    """Should the reserve's polish end on a plan the verdict rejects (a cheaper one, a little past
    a limit), the run keeps the feasible plan it had."""
    import viapoint.optimizers.hybrid as hybrid

    with Problem("paper-elbow", variant="test2") as problem:
        kept = minimize(problem, "cmaes-bfgs", seed=0, options={"polish_reserve": False})
        broken = problem.layout.encode(problem.initial_x)
        broken[problem.layout.via_points] = 1.0 + 1e-3  # the first via point's first joint past its limit
        real, reserve_end = hybrid.constrained_polish, OPTIMIZERS["cmaes-bfgs"].default_budget - 1

        def polish_to_a_broken_plan(objective, starts, options, race=None):
            if objective.weights is None and objective.budget == reserve_end:  # the reserve's polish
                return objective.adopt(broken, "ended past a joint limit")
            return real(objective, starts, options, race)

        monkeypatch.setattr(hybrid, "constrained_polish", polish_to_a_broken_plan)
        settled = minimize(problem, "cmaes-bfgs", seed=0)
        assert settled.message.endswith("; the reserve polished: ended past a joint limit, then settled on the "
                                        "feasible plan it started from")
        np.testing.assert_array_equal(settled.x, kept.x)
