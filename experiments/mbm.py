"""MotionBenchMaker problem files as viapoint scenarios.

MotionBenchMaker (MBM; Chamzas et al., RA-L 2022) describes a problem family by a problem
file naming a robot (its start state), a nominal scene of primitives, goal queries (a
pose offset from an object, with tolerances) and a scene variation.  What the fields mean
is MBM's C++ (KavrakiLab/motion_bench_maker f505427, over robowflex), followed here:

- **Scene** (``SceneSampler::sample``): every primitive's pose is moved by ``base_offset``
  in the world (``pose <- base_offset * pose``), then by one draw of the ``World``
  variation in the world, then each object named by another variation by a draw of its
  own in the object's frame (``pose <- pose * draw``, about its first primitive).
- **A draw** (robowflex ``TF::samplePose*``): the position offset per axis, the orientation
  roll, pitch, yaw uniform in ±bounds (pitch by the arc-cosine rule of ``RNG::uniformRPY``),
  turned as R_x(roll) R_y(pitch) R_z(yaw).  MBM picks the position's distribution with
  ``if (type.compare("uniform")) uniform else if (type.compare("gaussian")) gaussian``;
  ``compare`` is 0 on a match, so a variation labelled ``uniform`` draws a gaussian
  (standard deviation ``position``) and one labelled ``gaussian`` a uniform in
  ±``position``.  MBM's published datasets were made so, and so are ours (``AS_CODED``).
- **Goal** (``ProblemGenerator::setStateFromQuery``): the query's object pose times its
  ``offset`` is where the tool frame must be, the tool frame being the IK tip
  (``panda_link8``) times ``ee_offset``; ``position_tol`` is a world-aligned box's full
  sides, ``orientation_tol`` MoveIt's X-Y-Z Euler tolerances; a goal query is drawn
  uniformly, the start is the robot file's state.
- **Validity**: a sample whose start collides, or whose goal has no inverse-kinematics
  solution (viapoint's own, from the planned start) clear of the scene, is not a problem;
  "clear" on the shapes viapoint plans with, which contain the meshes MBM checks (a few
  millimetres more: MBM would take a few goals no viapoint plan could end at);
  it is counted with its reason (``Draws``), never dropped silently.  MBM also keeps only
  samples its planner solves within 60 s; that filter is not applied here.

Only primitive scenes (box, sphere, cylinder) and single-arm robots in ``ROBOTS`` import.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from viapoint.env import parse_scenario
from viapoint.env.problem.problem import robot_and_scene
from viapoint.env.problem.validation import read_yaml
from viapoint.experiments.seeding import stable_seed

__all__ = ["AS_CODED", "DRAWN", "ROBOTS", "VARIANTS", "Draws", "MBMError", "MBMProblem", "draw_scenarios",
           "drawn_scenarios", "load_problem", "mbm_distance", "sample_scene"]

#: MBM's variations as its code runs them (the labels swapped), not as they read.
AS_CODED = True
#: MBM robot files viapoint can plan for: the catalogue robot, its IK tip link's pose in the
#: catalogue robot's end-effector link (the tip is panda_link8; the catalogue's tool link
#: panda_grasptarget is 0.105 m along it, turned -pi/4 about z), its joints in order, and the
#: unplanned joints the robot state holds with the most the URDF allows each: MBM's state opens
#: the fingers 0.065 m, past the URDF's 0.04 (MoveIt's start-state adapter takes a state that
#: far out back onto the bound), so they are held open at 0.04 (``held_joints``).
ROBOTS = {"panda": ("franka-panda", ((0.0, 0.0, 0.105), (0.0, 0.0, -np.pi / 4)),
                    tuple(f"panda_joint{i}" for i in range(1, 8)),
                    {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04})}
#: viapoint's weights and via points for an imported problem (MBM's problems are feasibility problems).
VARIANTS = {"avoid": {"weights": {"obstacle": 1, "time": 1, "power": 0, "position": 1}, "via_points": 2},
            "balanced": {"weights": {"obstacle": 1, "time": 1, "power": 1, "position": 1}, "via_points": 2}}
PACKAGE = "package://motion_bench_maker/"
#: Where the vendored families' draws are kept (``drawn_scenarios``).
DRAWN = Path(__file__).resolve().parent / "suite" / "mbm" / "drawn"


class MBMError(ValueError):
    """A MotionBenchMaker file that cannot be imported; the message names the file and field."""


@dataclass(frozen=True)
class Primitive:
    kind: str  # box (full sides), sphere (radius), cylinder (height, radius): MoveIt's SolidPrimitive
    dimensions: tuple[float, ...]
    pose: np.ndarray  # (4, 4)


@dataclass(frozen=True)
class Variation:
    names: tuple[str, ...]
    position: np.ndarray
    orientation: np.ndarray  # roll, pitch, yaw bounds
    kind: str


@dataclass(frozen=True)
class GoalQuery:
    object: str
    tag: str
    offset: np.ndarray  # (4, 4)
    position_tolerance: tuple[float, float, float]
    orientation_tolerance: tuple[float, float, float]


@dataclass(frozen=True)
class MBMProblem:
    name: str
    robot: str
    start: np.ndarray
    tool_offset: np.ndarray  # (4, 4): the tool frame in the catalogue robot's end-effector link
    held: dict[str, float]  # unplanned joints (the fingers) at the robot state's positions
    base_offset: np.ndarray
    objects: dict[str, tuple[Primitive, ...]]
    variations: tuple[Variation, ...]
    goals: tuple[GoalQuery, ...]
    digest: str = ""  # of the files read and of this importer: what its draws depend on


@dataclass
class Draws:
    """What drawing a family's problems took: the draws made, and each skipped one's reason."""

    drawn: int = 0
    skipped: dict[int, str] = field(default_factory=dict)

    def summary(self) -> dict:
        reasons: dict[str, int] = {}
        for reason in self.skipped.values():
            reasons[reason] = reasons.get(reason, 0) + 1
        return {"drawn": self.drawn, "valid": self.drawn - len(self.skipped), "skipped": reasons}


def _pose(node: dict, where: str) -> np.ndarray:
    try:
        position, orientation = np.asarray(node["position"], float), np.asarray(node["orientation"], float)
    except (KeyError, TypeError, ValueError):
        raise MBMError(f"{where}: needs position [x, y, z] and orientation [x, y, z, w]") from None
    if position.shape != (3,) or orientation.shape != (4,) or not np.all(np.isfinite([*position, *orientation])):
        raise MBMError(f"{where}: needs position [x, y, z] and orientation [x, y, z, w]")
    if not 0.9 < np.linalg.norm(orientation) < 1.1:
        raise MBMError(f"{where}: orientation is not a unit quaternion (norm {np.linalg.norm(orientation):.3g})")
    return _transform(position, Rotation.from_quat(orientation).as_matrix())


def _transform(position, rotation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, position
    return out


def _file(root: Path, reference: str, where: str) -> Path:
    if not isinstance(reference, str) or not reference.startswith(PACKAGE):
        raise MBMError(f"{where}: expected a {PACKAGE}… path, got {reference!r}")
    path = (root / reference[len(PACKAGE):]).resolve()
    if root.resolve() not in path.parents or not path.is_file():
        raise MBMError(f"{where}: no file {reference!r} under {root}")
    return path


def _yaml(path: Path):
    return read_yaml(path, MBMError)


def load_problem(path: str | Path) -> MBMProblem:
    """Read an MBM problem file and the files it names (``package://motion_bench_maker/…``
    paths, resolved in the tree the file belongs to: the folder above its ``configs``)."""
    path = Path(path)
    root = next((p.parent for p in path.resolve().parents if p.name == "configs"), None)
    if root is None:
        raise MBMError(f"{path}: not inside a MotionBenchMaker tree (no 'configs' folder above it)")
    spec = _yaml(path)
    if not isinstance(spec, dict):
        raise MBMError(f"{path.name}: not a mapping")
    for key in ("robot_description", "scene", "queries", "variation", "base_offset", "ee_offset"):
        if key not in spec:
            raise MBMError(f"{path.name}: field {key!r} is missing")
    robot_file = _file(root, spec["robot_description"], f"{path.name}: robot_description")
    if robot_file.stem not in ROBOTS:
        raise MBMError(f"{path.name}: robot {robot_file.stem!r} cannot be imported (supported: {sorted(ROBOTS)})")
    robot, (tip_position, tip_rpy), joints, held = ROBOTS[robot_file.stem]
    if isinstance(spec["ee_offset"], list):
        raise MBMError(f"{path.name}: ee_offset: a list (several end-effectors) cannot be imported")
    start, held = _start(robot_file, joints, held)
    read = [path, robot_file] + [_file(root, spec[k], f"{path.name}: {k}") for k in ("scene", "queries", "variation")]
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in [*read, Path(__file__)])).hexdigest()
    tip_in_tool_link = np.linalg.inv(_transform(tip_position, Rotation.from_euler("xyz", tip_rpy).as_matrix()))
    return MBMProblem(
        name=path.stem,
        robot=robot,
        start=start,
        held=held,
        tool_offset=tip_in_tool_link @ _pose(spec["ee_offset"], f"{path.name}: ee_offset"),
        base_offset=_pose(spec["base_offset"], f"{path.name}: base_offset"),
        objects=_objects(_file(root, spec["scene"], f"{path.name}: scene")),
        variations=_variations(_file(root, spec["variation"], f"{path.name}: variation")),
        goals=_goals(_file(root, spec["queries"], f"{path.name}: queries")),
        digest=digest,
    )


def _start(path: Path, joints: tuple[str, ...], held: dict[str, float]) -> tuple[np.ndarray, dict[str, float]]:
    """The planned joints' start and the held joints' positions (each at most its bound in ``held``)."""
    state = (_yaml(path) or {}).get("robot_state", {}).get("joint_state", {})
    names, positions = state.get("name", []), state.get("position", [])
    missing = [j for j in joints if j not in names]
    if missing or len(names) != len(positions):
        wanted = missing[0] if missing else "a position per name"
        raise MBMError(f"{path.name}: robot_state.joint_state: needs {wanted}")
    at = {name: float(position) for name, position in zip(names, positions, strict=True)}
    return np.array([at[j] for j in joints]), {j: min(max(at.get(j, 0.0), 0.0), most) for j, most in held.items()}


def _objects(path: Path) -> dict[str, tuple[Primitive, ...]]:
    world = (_yaml(path) or {}).get("world", {})
    objects: dict[str, tuple[Primitive, ...]] = {}
    for i, item in enumerate(world.get("collision_objects") or []):
        where = f"{path.name}: world.collision_objects[{i}]"
        if item.get("meshes") or not item.get("primitives"):
            raise MBMError(f"{where}: only primitive objects import (no meshes)")
        primitives, poses = item["primitives"], item.get("primitive_poses") or []
        if len(primitives) != len(poses):
            raise MBMError(f"{where}: a pose per primitive is needed")
        parts = []
        for j, (primitive, pose) in enumerate(zip(primitives, poses, strict=True)):
            kind, dimensions = primitive.get("type"), tuple(float(d) for d in primitive.get("dimensions", ()))
            wanted = {"box": 3, "sphere": 1, "cylinder": 2}
            if kind not in wanted or len(dimensions) != wanted[kind] or min(dimensions, default=0) <= 0:
                raise MBMError(f"{where}.primitives[{j}]: a box [x, y, z], sphere [r] or cylinder [h, r] "
                               f"of positive sizes, got {kind} {list(dimensions)}")
            parts.append(Primitive(kind, dimensions, _pose(pose, f"{where}.primitive_poses[{j}]")))
        objects[str(item.get("id", f"object{i}")).strip()] = tuple(parts)
    if not objects:
        raise MBMError(f"{path.name}: world.collision_objects is empty")
    return objects


def _variations(path: Path) -> tuple[Variation, ...]:
    out = []
    for i, item in enumerate(_yaml(path) or []):
        where = f"{path.name}[{i}]"
        kind = item.get("type")
        if kind not in ("uniform", "gaussian"):
            raise MBMError(f"{where}: type must be uniform or gaussian, got {kind!r}")
        position, orientation = np.asarray(item.get("position"), float), np.asarray(item.get("orientation"), float)
        if position.shape != (3,) or orientation.shape != (3,) or np.any(position < 0) or np.any(orientation < 0):
            raise MBMError(f"{where}: position and orientation are three non-negative bounds each")
        out.append(Variation(tuple(item.get("names", ())), position, orientation, kind))
    return tuple(out)


def _goals(path: Path) -> tuple[GoalQuery, ...]:
    spec = _yaml(path) or {}
    queries = spec.get("goal_queries") or []
    if spec.get("start_queries"):
        raise MBMError(f"{path.name}: start_queries cannot be imported (the start is the robot file's state)")
    goals = {}
    for i, item in enumerate(queries):
        where = f"{path.name}: goal_queries[{i}]"
        offset = item.get("offset") or {}
        if str(item.get("attached", "false")).lower() == "true":
            raise MBMError(f"{where}: attached objects cannot be imported")
        for name in item.get("objects", ()):
            goal = GoalQuery(name, str(item.get("tag", "")), _pose(offset, f"{where}.offset"),
                             tuple(float(v) for v in offset.get("position_tol", (0.01,) * 3)),
                             tuple(float(v) for v in offset.get("orientation_tol", (0.01,) * 3)))
            goals[f"{name}_{goal.tag}"] = goal  # MBM keys them so: the same name twice is one query
    if not goals:
        raise MBMError(f"{path.name}: goal_queries is empty")
    return tuple(goals[key] for key in sorted(goals))  # a std::map's order


def _draw(variation: Variation, rng: np.random.Generator) -> np.ndarray:
    gaussian = (variation.kind == "uniform") == AS_CODED
    offset = rng.normal(0.0, variation.position) if gaussian else rng.uniform(-variation.position, variation.position)
    roll_b, pitch_b, yaw_b = variation.orientation
    roll = rng.uniform(max(-np.pi, -roll_b), min(np.pi, roll_b))
    low, high = max(-np.pi / 2, -pitch_b), min(np.pi / 2, pitch_b)
    pitch = np.arccos(rng.uniform(np.cos(high + np.pi / 2), np.cos(low + np.pi / 2))) - np.pi / 2
    yaw = rng.uniform(max(-np.pi, -yaw_b), min(np.pi, yaw_b))
    return _transform(offset, Rotation.from_euler("XYZ", [roll, pitch, yaw]).as_matrix())


def sample_scene(problem: MBMProblem, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """Every object's primitive poses in the robot's base frame, for one draw of the variations."""
    poses = {name: [problem.base_offset @ p.pose for p in parts] for name, parts in problem.objects.items()}
    for variation in problem.variations:
        if "World" in variation.names:
            world = _draw(variation, rng)
            poses = {name: [world @ pose for pose in own] for name, own in poses.items()}
    for variation in problem.variations:
        if "World" in variation.names:
            continue
        for name in variation.names:
            if name not in poses:
                raise MBMError(f"variation: no object {name!r} in the scene")
            anchor = poses[name][0]
            moved = anchor @ _draw(variation, rng) @ np.linalg.inv(anchor)
            poses[name] = [moved @ pose for pose in poses[name]]
    return poses


def _obstacle(primitive: Primitive, pose: np.ndarray) -> dict:
    quaternion = [float(v) for v in Rotation.from_matrix(pose[:3, :3]).as_quat()]
    position = [float(v) for v in pose[:3, 3]]
    if primitive.kind == "box":
        return {"type": "box", "position": position, "orientation": quaternion,
                "half_extents": [d / 2 for d in primitive.dimensions]}
    if primitive.kind == "cylinder":
        height, radius = primitive.dimensions
        return {"type": "cylinder", "position": position, "orientation": quaternion, "radius": radius,
                "length": height}
    return {"type": "sphere", "position": position, "radius": primitive.dimensions[0]}


def scenario_of(problem: MBMProblem, rng: np.random.Generator, name: str) -> tuple[dict, np.ndarray]:
    """One draw of ``problem`` as a viapoint scenario (not yet grounded), and the query's tool pose (4, 4)."""
    poses = sample_scene(problem, rng)
    goal = problem.goals[int(rng.integers(len(problem.goals)))]
    target = poses[goal.object][0] @ goal.offset
    obstacles = [_obstacle(p, pose) for key, parts in problem.objects.items() for p, pose in zip(parts, poses[key],
                                                                                               strict=True)]
    if len(obstacles) > 64:
        raise MBMError(f"{problem.name}: {len(obstacles)} primitives; a scenario holds at most 64")
    return {
        "name": name,
        "description": f"MotionBenchMaker {problem.name}: goal {goal.object}_{goal.tag}",
        "robot": problem.robot,
        "start": {"configuration": [float(v) for v in problem.start]},
        "goal": {"position": [float(v) for v in target[:3, 3]],
                 "orientation": [float(v) for v in Rotation.from_matrix(target[:3, :3]).as_quat()],
                 "position_tolerance": list(goal.position_tolerance),
                 "orientation_tolerance": list(goal.orientation_tolerance)},
        "held_joints": dict(problem.held),
        "ee_offset": {"position": [float(v) for v in problem.tool_offset[:3, 3]],
                      "orientation": [float(v) for v in Rotation.from_matrix(problem.tool_offset[:3, :3]).as_quat()]},
        "reference_duration": 4.0,
        "samples": 50,
        "collision_oversampling": 2,
        "obstacles": obstacles,
        "variants": VARIANTS,
    }, target


#: MBM's IK acceptance (``ProblemGenerator::setStateFromQuery``: approximate solutions whose
#: MoveIt constraint distance is at most ``valid_distance`` = 0.05, clear of the scene).  The
#: distance is the constraint set's sum of weighted distances (robowflex ``IKQuery::getMessage``:
#: the position constraint weighs 1, the orientation one 1/2): the position error's length + 1/2
#: the sum of the X-Y-Z Euler angles of the orientation error, each folded as MoveIt folds them,
#: min(|a|, pi - |a|) (``mbm_distance``).
IK_DISTANCE, ORIENTATION_WEIGHT = 0.05, 0.5
#: MBM makes 200 IK attempts, each a 10 ms search that MoveIt's collision check steers; viapoint's
#: projection is batched and blind to obstacles, so it starts from many more seeds, checked after.
IK_SEEDS = 2000
#: Gauss-Newton steps per seed (the projection's own default for a pose).
IK_ITERATIONS = 100
#: Where no seed reaches the pose, the nearest few go on by least squares of the error itself
#: (a pose out of reach stops the projection short; MBM accepts approximate solutions).
IK_POLISHED = 10


def mbm_distance(offsets: np.ndarray, relative: np.ndarray) -> np.ndarray:
    """MoveIt's constraint distance (S,) of tool poses off the query's by ``offsets`` (S, 3) and
    turned by ``relative`` = R_query^T R_tool (S, 3, 3) (``IK_DISTANCE``)."""
    angles = np.abs(Rotation.from_matrix(relative).as_euler("XYZ"))
    return np.linalg.norm(offsets, axis=-1) + ORIENTATION_WEIGHT * np.minimum(angles, np.pi - angles).sum(axis=-1)


class _Grounding:
    """The robot and a family's scene, built once: each draw moves the obstacles, then looks for
    MBM's goal configuration (collision-free IK within ``IK_DISTANCE`` of the query pose)."""

    def __init__(self, scenario: dict) -> None:
        self.scene, self.evaluator = robot_and_scene(parse_scenario(scenario, scenario["name"]))
        self.limits = self.scene.joint_limits

    def close(self) -> None:
        self.scene.close()

    def _place(self, scenario: dict) -> None:
        for k, obstacle in enumerate(scenario["obstacles"]):
            self.scene.move_obstacle(k, obstacle["position"], obstacle.get("orientation", [0, 0, 0, 1]))

    def _clear(self, qs: np.ndarray) -> np.ndarray:
        """Clear of the scene on the shapes viapoint plans with (the hot path's, which contain the
        meshes MBM checks: a goal only they clear would be infeasible for every viapoint verdict)."""
        obstacles = self.scene.obstacles
        centres = np.array([o.position for o in obstacles], dtype=float)
        rotations = np.array([Rotation.from_quat(o.orientation).as_matrix() for o in obstacles])
        return self.evaluator.distances(qs, centres, rotations).min(axis=1) >= 0.0

    def tool(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's position and orientation at configuration q."""
        return self.evaluator.end_effector(q)[0], self.evaluator.tool_rotations(q)[0]

    def _distances(self, qs: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        relative = np.einsum("ji,sjk->sik", rotation, self.evaluator.tool_rotations(qs))
        return mbm_distance(self.evaluator.end_effector(qs) - position, relative)

    def ground(self, scenario: dict, target: np.ndarray, rng: np.random.Generator) -> tuple[str | None, np.ndarray]:
        """``(None, configuration)`` for a valid draw, or ``(reason, start)``."""
        self._place(scenario)
        start = np.asarray(scenario["start"]["configuration"], dtype=float)
        if not self._clear(start[None])[0]:
            return "start in collision", start
        position, rotation = target[:3, 3], target[:3, :3]
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        # all seeds at once: damped Gauss-Newton onto the pose (``project_on_pose``, as the on-goal
        # projection), from the start and uniform draws of the joint box
        seeds = np.vstack([np.clip(start, lo, hi), rng.uniform(lo, hi, size=(IK_SEEDS - 1, len(lo)))])
        solved = self.evaluator.project_on_pose(seeds, position, rotation, self.limits, IK_ITERATIONS)
        distances = self._distances(solved, position, rotation)
        if not np.any(distances <= IK_DISTANCE):

            def error(q: np.ndarray) -> np.ndarray:
                point, turn = self.tool(q)
                return np.concatenate([point - position,
                                       ORIENTATION_WEIGHT * Rotation.from_matrix(rotation.T @ turn).as_rotvec()])

            for index in np.argsort(distances, kind="stable")[:IK_POLISHED]:
                solved[index] = least_squares(error, solved[index], bounds=(lo, hi), max_nfev=100).x
            distances = self._distances(solved, position, rotation)
        near = np.flatnonzero(distances <= IK_DISTANCE)
        if not len(near):
            return "goal unreachable", start
        near = near[np.argsort(distances[near], kind="stable")]
        clear = near[self._clear(solved[near])]
        return (None, solved[clear[0]]) if len(clear) else ("goal in collision", start)


def draw_scenarios(problem: MBMProblem, count: int, family: str,
                   most_draws: int = 1000) -> tuple[list[dict], Draws]:
    """The first ``count`` valid draws of ``problem`` (draw k from the seed (family, k): each is
    the same wherever it is made), and what was drawn and skipped on the way.  A valid draw's
    goal is the tool pose of its grounded configuration (MBM's planners get that configuration
    as their goal), with the query's tolerances; the configuration seeds viapoint's IK."""
    draws, out, grounding = Draws(), [], None
    try:
        while len(out) < count:
            if draws.drawn >= most_draws:
                raise MBMError(f"{family}: {len(out)} valid problems in {most_draws} draws ({draws.summary()})")
            rng = np.random.default_rng([draws.drawn, stable_seed(family)])
            scenario, target = scenario_of(problem, rng, f"{problem.name}~{family}-{draws.drawn}")
            grounding = grounding or _Grounding(scenario)
            reason, q = grounding.ground(scenario, target, rng)
            if reason is None:
                point, turn = grounding.tool(q)
                scenario["goal"] |= {"position": [float(v) for v in point],
                                     "orientation": [float(v) for v in Rotation.from_matrix(turn).as_quat()],
                                     "ik_seed": [float(v) for v in q]}
                out.append(scenario)
            else:
                draws.skipped[draws.drawn] = reason
            draws.drawn += 1
    finally:
        if grounding is not None:
            grounding.close()
    return out, draws


def drawn_scenarios(problem: MBMProblem, count: int, family: str, folder: Path | None = None) -> list[dict]:
    """``draw_scenarios``' first ``count`` valid draws, kept in ``folder`` (default: ``drawn`` beside
    the vendored tree) as ``<family>.json`` with the draws' record: a family is drawn once (a valid
    draw takes 10 to 100 draws of its scene, each a second or two), and again only when its MBM
    files, this importer or ``count`` outgrow what was kept."""
    path = (folder or DRAWN) / f"{family}.json"
    if path.is_file():
        kept = json.loads(path.read_text())
        if kept.get("digest") == problem.digest and len(kept.get("scenarios", [])) >= count:
            return kept["scenarios"][:count]
    scenarios, draws = draw_scenarios(problem, count, family)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".{os.getpid()}.part")
    partial.write_text(json.dumps({"family": family, "problem": problem.name, "digest": problem.digest,
                                   "draws": draws.summary(), "scenarios": scenarios}, indent=1))
    os.replace(partial, path)
    return scenarios
