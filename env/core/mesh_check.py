"""The hot path's link shapes held against PyBullet's meshes on random configurations.

Used by the tests (the slack bounds) and by ``make bench`` (the slack table): a sphere, a
posed box and a posed cylinder are put near a random mesh link of each random
configuration, and both PyBullet's closest points and the compiled kernel measure them.
"""

from __future__ import annotations

import numpy as np

from viapoint.env.core.evaluator import TrajectoryEvaluator
from viapoint.env.robot.model import scipy_rotation
from viapoint.env.robot.robots import get_robot
from viapoint.env.robot.scene import Obstacle, Scene

__all__ = ["mesh_distances"]


def _obstacles(seed: int) -> list[Obstacle]:
    return [
        Obstacle("sphere", (1.0, 1.0, 1.0), radius=0.04),
        Obstacle("box", (1.0, 1.0, 1.0), half_extents=(0.05, 0.03, 0.08),
                 orientation=tuple(scipy_rotation().random(random_state=seed).as_quat())),
        Obstacle("cylinder", (1.0, 1.0, 1.0), radius=0.03, length=0.12,
                 orientation=tuple(scipy_rotation().random(random_state=seed + 1).as_quat())),
    ]


def mesh_distances(robot_name: str, configurations: int, seed: int, *,
                   capsules_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """PyBullet's distances and the kernel's, both (configurations, 3).

    Each configuration is uniform within the joint limits; the three obstacles are put at a
    random mesh link's origin plus N(0, 12 cm) per axis.  ``capsules_only`` measures the
    enclosing capsules alone (the broad phase, and the geometry before fitted hulls).
    """
    rng = np.random.default_rng(seed)
    scene = Scene(get_robot(robot_name), _obstacles(seed))
    try:
        evaluator = TrajectoryEvaluator(scene.robot, scene.joint_names, scene.ee_link_name, scene.ee_offset,
                                        scene.obstacles, (0.0, 0.0, -9.81), scene.actuator_inertia)
        if capsules_only:
            evaluator.drop_hulls()
        pairs = zip(evaluator.kernel_model.capsule_link, evaluator.shapes, strict=True)
        links = sorted({int(link) for link, shape in pairs if shape.capsule.points is not None and link >= 0})
        lo, hi = scene.joint_limits.T
        qs = rng.uniform(lo, hi, (configurations, scene.dof))
        near = rng.choice(links, configurations)
        origins = np.array([evaluator.points(q[None], [link], np.zeros((1, 3)))[0, 0]
                            for q, link in zip(qs, near, strict=True)])
        centres = origins[:, None, :] + rng.normal(0.0, 0.12, (configurations, 3, 3))
        bullet = np.empty((configurations, 3))
        for row in range(configurations):
            for k in range(3):
                scene.move_obstacle(k, centres[row, k])
            bullet[row] = scene.distances(qs[row:row + 1])[0]
        ours = evaluator.distances(qs, centres)
    finally:
        scene.close()
    return bullet, ours
