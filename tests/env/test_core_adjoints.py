"""Each reverse-mode piece of the compiled core on its own, as Pinocchio tests its derivatives.

For a map y = f(x) with a hand-written adjoint x̄ = Jᵀ ȳ, two checks: the dot-product
test ⟨J v, w⟩ = ⟨v, Jᵀ w⟩ for random v and w, with J v from Richardson-extrapolated
central differences of f itself; and the whole Jᵀ against those differences, one
input direction at a time.  The pieces: RNEA with the link poses held
(``dynamics.rnea_vjp``), forward kinematics (``kinematics.kinematics_vjp``), the
capsule distances with the poses held (``distance.distance_vjp``), the spline's
construction and samples (``spline.spline_vjp``, ``spline.sample_vjp``) and the
design map (``DesignLayout`` knots and ``join``).  Link orientations are perturbed
as R' = exp([ω]×) R, which is what the moment-form orientation adjoint pairs with.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from viapoint.env import Problem
from viapoint.env.core.distance import distance_vjp, distances
from viapoint.env.core.dynamics import rnea, rnea_vjp
from viapoint.env.core.kinematics import frames, kinematics_vjp
from viapoint.env.core.spline import clamped_coefficients, sample_vjp, segment_of, spline_state, spline_vjp
from viapoint.env.core.structures import Adjoint, KnotAdjoint, Spline, new_adjoint, new_data
from viapoint.env.problem.scenario import load_scenario


def _extrapolated(f, h: float = 1e-4) -> np.ndarray:
    """d/ds f(s) at s = 0 by central differences at h and h/2, extrapolated (error O(h^4))."""

    def central(step):
        return (f(step) - f(-step)) / (2.0 * step)

    return (4.0 * central(h / 2) - central(h)) / 3.0


def _check(forward, adjoint, inputs: int, outputs: int, rng, rtol=1e-7):
    """The dot-product test and Jᵀ column by column for ``forward(v, s) = f(x + s v)``."""
    for _ in range(3):
        v, w = rng.normal(size=inputs), rng.normal(size=outputs)
        jv = _extrapolated(lambda s, v=v: forward(v, s))
        assert jv @ w == pytest.approx(v @ adjoint(w), rel=rtol, abs=1e-9)
    transpose = np.array([adjoint(np.eye(outputs)[k]) for k in range(outputs)])  # (outputs, inputs)
    directions = np.eye(inputs)
    jacobian = np.array([_extrapolated(lambda s, e=e: forward(e, s)) for e in directions]).T
    scale = np.abs(jacobian).max()
    assert scale > 0
    np.testing.assert_allclose(transpose, jacobian, rtol=0, atol=rtol * scale)


POSED = Path(__file__).parent / "scenarios" / "panda-posed.yaml"


@pytest.fixture(scope="module", params=["paper-elbow", "iiwa-reach", "panda-shelf", "general", "posed"])
def model(request):
    """Each robot kind's kernel model; "general": the iiwa with random axes, centres of mass and
    full inertia tensors (every term of the sweeps non-zero); "posed": the Panda among a rotated
    box and a cylinder."""
    scenario = {"general": "iiwa-reach", "posed": load_scenario(POSED)}.get(request.param, request.param)
    with Problem(scenario) as problem:
        model, obstacles = problem.evaluator.kernel_model, problem.evaluator.obstacles
        poses = problem.evaluator.poses(problem.obstacle_centres())
        q0 = problem.initial_x[-problem.dof:]
    if request.param == "general":
        rng = np.random.default_rng(3)
        axes = rng.normal(size=model.axis.shape)
        axes[model.slot < 0] = 0.0
        axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-300)
        roots = rng.normal(size=model.inertia.shape) * 0.1
        model = model._replace(axis=np.ascontiguousarray(axes), com=rng.normal(size=model.com.shape) * 0.05,
                               inertia=np.ascontiguousarray(roots @ roots.transpose(0, 2, 1)),
                               rotor=rng.uniform(0.0, 0.5, model.rotor.shape))
    return model, obstacles, poses, q0


def _perturbed(data, base_R, base_p, v, s):
    """data's poses moved by s v: origins by v[:3L], orientations by exp([s ω]×) with ω = v[3L:]."""
    links = base_p.shape[0]
    data.p[:] = base_p + s * v[: 3 * links].reshape(links, 3)
    turns = Rotation.from_rotvec(s * v[3 * links:].reshape(links, 3)).as_matrix()
    data.R[:] = turns @ base_R


def _pose_adjoint(bar) -> np.ndarray:
    return np.concatenate([bar.point.ravel(), bar.rotation.ravel()])


def test_rnea_vjp_with_the_poses_held(model):
    """Torques as a function of (qd, qdd, link origins, link orientations)."""
    model, _, _, q0 = model
    n, links = model.rotor.size, model.parent.size
    rng = np.random.default_rng(4)
    qd, qdd = rng.normal(size=n), rng.normal(size=n)
    data = new_data(model)
    frames(model, data, q0)
    base_R, base_p = data.R.copy(), data.p.copy()

    def forward(v, s):
        _perturbed(data, base_R, base_p, v[2 * n:], s)
        tau = np.empty(n)
        rnea(model, data, qd + s * v[:n], qdd + s * v[n:2 * n], tau)
        return tau

    def adjoint(w):
        data.R[:], data.p[:] = base_R, base_p
        rnea(model, data, qd, qdd, np.empty(n))
        bar = new_adjoint(model)
        rnea_vjp(model, data, qd, qdd, w, bar)
        return np.concatenate([bar.qd, bar.qdd, _pose_adjoint(bar)])

    _check(forward, adjoint, 2 * n + 6 * links, n, rng)


def test_kinematics_vjp(model):
    """Link origins and orientations as a function of q (the orientation's derivative read as the
    world angular rate ω with dR Rᵀ = [ω]×)."""
    model, _, _, q0 = model
    n, links = model.rotor.size, model.parent.size
    rng = np.random.default_rng(5)
    data = new_data(model)
    frames(model, data, q0)
    base_R = data.R.copy()

    def forward(v, s):
        frames(model, data, q0 + s * v)
        # the rotation from the base orientation, as a rotation vector: linear in s to first order
        turn = Rotation.from_matrix(data.R @ base_R.transpose(0, 2, 1)).as_rotvec()
        return np.concatenate([data.p.ravel(), turn.ravel()])

    def adjoint(w):
        frames(model, data, q0)
        bar = new_adjoint(model)
        bar.point[:] = w[: 3 * links].reshape(links, 3)
        bar.rotation[:] = w[3 * links:].reshape(links, 3)
        kinematics_vjp(model, data, bar)
        return bar.q.copy()

    _check(forward, adjoint, n, 6 * links, rng)


def test_distance_vjp_with_the_poses_held(model):
    """Each obstacle's signed distance as a function of the link poses, near the start (where
    the closest capsule, face and point do not change within the step)."""
    model, obstacles, poses, q0 = model
    if not obstacles.kind.size:
        pytest.skip("this scenario has no obstacles")  # pragma: no cover - every fixture has some
    links = model.parent.size
    rng = np.random.default_rng(6)
    data = new_data(model)
    frames(model, data, q0)
    base_R, base_p = data.R.copy(), data.p.copy()
    count = obstacles.kind.size

    def forward(v, s):
        _perturbed(data, base_R, base_p, v, s)
        out = np.empty(count)
        distances(model, obstacles, poses, data, out)
        return out

    def adjoint(w):
        data.R[:], data.p[:] = base_R, base_p
        bar = new_adjoint(model)
        for k in range(count):
            distance_vjp(model, obstacles, poses, data, k, w[k], bar)
        return _pose_adjoint(bar)

    _check(forward, adjoint, 6 * links, count, rng)


def _knots(rng, count: int, n: int = 3) -> tuple[np.ndarray, np.ndarray]:
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.2, 3.0, count - 1))])
    return times, rng.uniform(-2, 2, (count, n))


def _coefficients(times, positions) -> np.ndarray:
    out = np.empty((len(times) - 1, 4, positions.shape[1]))
    clamped_coefficients(np.ascontiguousarray(times), np.ascontiguousarray(positions), out)
    return out


@pytest.mark.parametrize("count", [2, 3, 6])
def test_spline_vjp(count):
    """The clamped spline's coefficients as a function of its knot times (the first held at 0)
    and positions."""
    rng = np.random.default_rng(count)
    times, positions = _knots(rng, count)
    size = count * 3 + count - 1

    def split(v):
        return np.concatenate([[0.0], v[: count - 1]]), v[count - 1:].reshape(count, 3)

    def forward(v, s):
        dt, dp = split(v)
        return _coefficients(times + s * dt, positions + s * dp).ravel()

    def adjoint(w):
        spline = Spline(times, positions, _coefficients(times, positions))
        knot = KnotAdjoint(w.reshape(count - 1, 4, 3).copy(), np.zeros(count), np.zeros((count, 3)))
        spline_vjp(spline, knot)
        return np.concatenate([knot.times[1:], knot.positions.ravel()])

    _check(forward, adjoint, size, (count - 1) * 12, rng)


@pytest.mark.parametrize("fraction", [0.0, 0.37, 0.81, 1.0])
def test_sample_vjp(fraction):
    """q, qd, qdd at t = T * fraction as a function of the knots (the instant moves with T)."""
    rng = np.random.default_rng(int(fraction * 100))
    count, n = 4, 3
    times, positions = _knots(rng, count, n)
    times[1:] += 0.05  # keep the sample inside one segment for the step taken

    def split(v):
        return np.concatenate([[0.0], v[: count - 1]]), v[count - 1:].reshape(count, n)

    def state(t_knots, p_knots):
        spline = Spline(t_knots, p_knots, _coefficients(t_knots, p_knots))
        t = t_knots[-1] * fraction
        q, qd, qdd = np.empty(n), np.empty(n), np.empty(n)
        spline_state(spline, t, segment_of(t_knots, t, 0), q, qd, qdd)
        return np.concatenate([q, qd, qdd])

    def forward(v, s):
        dt, dp = split(v)
        return state(times + s * dt, positions + s * dp)

    def adjoint(w):
        spline = Spline(times, positions, _coefficients(times, positions))
        bar = new_adjoint_like(n)
        bar.q[:], bar.qd[:], bar.qdd[:] = w[:n], w[n:2 * n], w[2 * n:]
        knot = KnotAdjoint(np.zeros((count - 1, 4, n)), np.zeros(count), np.zeros((count, n)))
        sample_vjp(spline, times[-1] * fraction, fraction, bar, knot)
        spline_vjp(spline, knot)
        return np.concatenate([knot.times[1:], knot.positions.ravel()])

    _check(forward, adjoint, count - 1 + count * n, 3 * n, rng, rtol=1e-6)


def new_adjoint_like(n: int) -> Adjoint:
    """A zeroed ``Adjoint`` of n joints and one link (sample_vjp reads only its q, qd, qdd)."""
    return Adjoint(*(np.zeros(n) for _ in range(3)), *(np.zeros((1, 3)) for _ in range(11)), np.zeros((8, 3)))


@pytest.mark.parametrize("scenario", ["paper-two-link", "iiwa-reach"])
def test_design_map_is_linear_and_join_is_its_transpose(scenario):
    """The knots (interior times and positions, T, the final configuration) are the design vector's
    entries: ``knots`` is linear in x with ``join`` as its transpose, the map the gradient's last
    step relies on."""
    with Problem(scenario, variant=None) as problem:
        layout, start = problem.layout, problem.start
        rng = np.random.default_rng(12)
        x = layout.decode(rng.uniform(-0.5, 0.5, layout.size))
        times, positions = layout.knots(x, start)
        for _ in range(3):
            v = rng.normal(size=x.size) * 1e-3
            dt, dp = (a - b for a, b in zip(layout.knots(x + v, start), (times, positions), strict=True))
            wt, wp = rng.normal(size=times.shape), rng.normal(size=positions.shape)
            pulled = layout.join(wt[1:-1], wp[1:-1], wt[-1], wp[-1])
            assert dt @ wt + np.sum(dp * wp) == pytest.approx(v @ pulled, rel=1e-9)
