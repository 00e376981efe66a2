"""Joint friction: the Panda's is Gaz et al.'s identified model, the iiwa's the URDF's damping;
it is in the inverse dynamics, the power criterion, its gradient, retime and the replay."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from viapoint.env import Problem
from viapoint.env.motion.simulate import simulate
from viapoint.optimizers.registry import minimize

# Gaz et al. 2019, get_FrictionTorque.m: A, offset (qdotsign), alpha per joint
GAZ_A = [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]
GAZ_OFFSET = [0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526]
GAZ_ALPHA = [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336]


def test_the_pandas_friction_is_gaz_et_al():
    rates = np.linspace(-2.5, 2.5, 101)[:, None] * np.ones(7)
    A, o, alpha = (np.array(v) for v in (GAZ_A, GAZ_OFFSET, GAZ_ALPHA))
    expected = -A / (1 + np.exp(-alpha * o)) + A / (1 + np.exp(-alpha * (rates + o)))
    with Problem("panda-shelf") as problem:
        np.testing.assert_allclose(problem.scene.friction.torque(rates), expected, rtol=1e-12, atol=1e-15)
        assert not problem.scene.friction.viscous.any()  # pybullet_data's Panda has no damping


def test_the_iiwas_friction_is_the_damping_pybullet_loads():
    with Problem("iiwa-reach") as problem:
        scene = problem.scene
        damping = [pybullet.getJointInfo(scene.body, j, physicsClientId=scene.client._client)[6]
                   for j in scene.joint_indices]
        np.testing.assert_array_equal(scene.friction.viscous, damping)
        assert damping == [0.5] * 7 and not scene.friction.amplitude.any()


def test_frictions_share_of_f3_by_hand():
    """f3 on the cost grid, by hand: PyBullet's rigid-body torques plus 0.5 q̇, times q̇, squared,
    summed and integrated by the trapezoid rule; friction's share is what the damping changes."""
    with Problem("iiwa-reach", variant="balanced", final="free") as problem:
        z = problem.layout.encode(problem.initial_x)
        x = problem.layout.decode(np.clip(z + 0.2 * np.random.default_rng(2).normal(size=z.size), -0.95, 0.95))
        evaluation = problem.evaluate(x)
        motion, scene = evaluation.motion, problem.scene
        rigid = []
        for q, qd, qdd in zip(motion.q, motion.qd, motion.qdd, strict=True):
            full = [list(v) for v in (q, qd, qdd)]  # the iiwa's seven joints are all it has
            rigid.append(pybullet.calculateInverseDynamics(scene.body, *full, physicsClientId=scene.client._client))
        rigid = np.array(rigid)
        with_friction = np.trapezoid(np.sum(((rigid + 0.5 * motion.qd) * motion.qd) ** 2, axis=1), motion.t)
        without = np.trapezoid(np.sum((rigid * motion.qd) ** 2, axis=1), motion.t)
        assert evaluation.criteria["power"] == pytest.approx(with_friction, rel=1e-9)
        # a share the cost sees; here negative: the damping does part of the braking the motors did
        assert abs(with_friction - without) / with_friction > 0.01


@pytest.mark.parametrize(("scenario", "variant"), [("iiwa-reach", "avoid"), ("iiwa-reach", "balanced")])
def test_a_stock_replay_of_the_iiwa_tracks_its_plan(scenario, variant):
    """PyBullet with the URDF as loaded (its joints damped by 0.5 N m s/rad) follows the plan to
    1e-3 rad with feed-forward + PD: the plan's torques hold the damping."""
    with Problem(scenario, variant=variant) as problem:
        x = minimize(problem, "cmaes", seed=0, budget=1500).x
        run = simulate(problem, x).summary()["feed_forward_and_pd"]
    assert max(run["max_error_rad"]) < 1e-3 and not run["saturated"]
