"""The environment's edges: every argument checked, wrong actions refused, options honoured."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


@pytest.fixture(scope="module")
def planner():
    environment = gym.make("viapoint/TwoLinkPlanar-v0")
    yield environment
    environment.close()


@pytest.mark.parametrize("action", [None, 0.5, np.zeros(8), np.zeros((1, 6)), "abc"])
def test_actions_of_the_wrong_shape_are_refused(planner, action):
    planner.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected (an array of )?shape \(6,\)"):
        planner.unwrapped.step(action)


def test_an_elbow_action_is_not_a_two_link_action(planner):
    elbow = gym.make("viapoint/Elbow3R-v0")
    try:
        _, info = elbow.reset(seed=0)
        planner.reset(seed=0)
        with pytest.raises(ValueError, match="expected shape"):
            planner.unwrapped.step(info["initial_action"])
    finally:
        elbow.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"samples": 0}, "samples: must be between 3 and 5000"),
        ({"samples": 3.7}, "samples: must be an integer"),
        ({"via_points": True}, "via_points: must be an integer"),
        ({"via_points": 1.0}, "via_points: must be an integer"),
        ({"obstacle_spread": "x"}, "obstacle_spread: must be a number"),
        ({"goal_spread": float("nan")}, "goal_spread: must be a finite number"),
        ({"render_mode": "ansi"}, r"render_mode: must be None or one of \['rgb_array', 'human'\]"),
        ({"weights": {"time": "fast"}}, "weights.time: must be a number"),
        ({"scenario": 3}, "scenario: must be a scenario name"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("viapoint/PathPlanning-v0", **kwargs)


def test_human_mode_without_a_display_is_refused_before_any_work(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match=r"render_mode: 'human' opens PyBullet's GUI window: it needs a display"
                                         r".*render_mode='rgb_array'.*xvfb-run"):
        gym.make("viapoint/PandaReach-v0", render_mode="human")


def test_numpy_integers_are_integers():
    environment = gym.make("viapoint/PathPlanning-v0", via_points=np.int64(2), samples=np.int32(20))
    try:
        assert environment.action_space.shape == (2 + 2 * 2 + 1 + 2,)
        assert environment.unwrapped.problem.samples == 20
    finally:
        environment.close()


def test_unreachable_goal_draws_fall_back_and_say_so():
    environment = gym.make("viapoint/PathPlanning-v0", goal_spread=50.0)  # far beyond a 2 m arm's reach
    try:
        observation, info = environment.reset(seed=0)
        assert info["goal_fallback"] is True and info["goal_redraws"] == 20
        np.testing.assert_allclose(observation[2:5], [0.0, 1.99, 0.0], atol=1e-6)  # the nominal goal
    finally:
        environment.close()


def test_reset_options_fix_the_goal_and_obstacles(planner):
    goal, obstacles = [0.5, 1.5, 0.0], [[1.5, 1.0, 0.0], [1.0, -1.0, 0.0]]
    observation, info = planner.reset(seed=0, options={"goal": goal, "obstacles": obstacles})
    np.testing.assert_allclose(observation[2:5], goal, atol=1e-6)
    np.testing.assert_allclose(observation[5 + 1 : 5 + 4], obstacles[0], atol=1e-6)
    problem = planner.unwrapped.problem
    start = problem.layout.decode(info["initial_action"])
    np.testing.assert_allclose(problem.end_effector(start[-problem.dof :]), goal, atol=1e-5)
    _, reward, *_, step_info = planner.step(info["initial_action"])
    assert np.isfinite(reward) and step_info["metrics"]["ee_error_m"] < 1e-4
    with pytest.raises(ValueError, match="unknown key 'seed'"):
        planner.reset(options={"seed": 1})
    with pytest.raises(ValueError, match="obstacles: expected 2 point"):
        planner.reset(options={"obstacles": [[0, 0, 0]]})


def test_info_carries_the_verdict_and_the_reward_is_the_cost_grid_objective(planner):
    from viapoint.env import Problem

    _, info = planner.reset(seed=0)
    _, reward, *_, step = planner.step(info["initial_action"])
    assert step["feasible"] is False and step["violations"] == ["collision"]
    with Problem("paper-two-link", variant="test2") as problem:
        # the action is float32, so the design differs from initial_x by float32 rounding
        assert reward == pytest.approx(-problem.evaluate(problem.initial_x).objective, rel=1e-6)


def test_batched_verdict_equals_the_reports_verdict():
    """The env's per-step verdict (collision grid refined where it matters) names exactly the
    violations that the result verdict (the whole dense grid) names."""
    from viapoint.env import Problem
    from viapoint.env.envs.tasks import TaskSampler, score

    with Problem("paper-two-link", variant="test2") as problem:
        rng = np.random.default_rng(3)
        start = problem.layout.encode(problem.initial_x)
        actions = np.vstack([start + rng.normal(0.0, scale, (12, start.size)) for scale in (0.02, 0.2, 1.0)])
        actions = np.clip(actions, -1.0, 1.0)
        tasks = [TaskSampler(problem, 0.0, 0.0).nominal] * len(actions)
        _, columns, _ = score(problem, actions, tasks)
        X = problem.design(problem.layout.decode(actions))
        expected = [problem.judge(problem.report(x)).violations for x in X]
        assert [list(v) for v in columns["violations"]] == expected
        assert list(columns["feasible"]) == [not v for v in expected]
        assert any(expected) and not all(expected)  # both kinds are in the sample

