"""Every analytic Jacobian against central differences at random states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from beliefsim.models import DiffDrive, LinearMotion, LinearSensor, RangeBearing

coord = st.floats(min_value=-50, max_value=50, allow_nan=False)
heading = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)  # away from the +-pi wrap
rate = st.floats(min_value=-10, max_value=10, allow_nan=False)

DD = DiffDrive(0.1, 0.3, 0.125, np.diag([0.1, 0.01]))
RB = RangeBearing(np.array([10.0, 10.0]), np.diag([0.1, 0.01]))


def num_jac(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((fun(x + d) - fun(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, rate, rate)
def test_diffdrive_F_x_and_F_w(x: float, y: float, th: float, ur: float, ul: float) -> None:
    s = np.array([x, y, th])
    u = np.array([ur, ul])
    F = DD.F_x(s, u)
    np.testing.assert_allclose(F, num_jac(lambda v: DD.f(v, u), s), rtol=1e-6, atol=1e-8)
    W = DD.F_w(s, u)
    # f(x, u, w) near w = 0 stays away from the heading wrap for |th| <= 3
    np.testing.assert_allclose(
        W, num_jac(lambda w: DD.f(s, u, w), np.zeros(2)), rtol=1e-6, atol=1e-8
    )
    np.testing.assert_allclose(DD.Q(s, u), W @ DD.noise_cov @ W.T, rtol=0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading)
def test_range_bearing_H(x: float, y: float, th: float) -> None:
    s = np.array([x, y, th])
    rho = math.hypot(10 - x, 10 - y)
    assume(rho > 0.5)  # away from the landmark singularity
    # keep the bearing away from its +-pi wrap so a central difference is valid
    assume(abs(abs(math.atan2(10 - y, 10 - x) - th) - math.pi) > 0.05)
    beta = RB.h(s)[1]
    assume(abs(abs(beta) - math.pi) > 0.05)
    H = RB.H(s)
    np.testing.assert_allclose(H, num_jac(RB.h, s, eps=1e-7), rtol=1e-5, atol=1e-7)


@given(coord, coord)
def test_linear_models_jacobians(x: float, y: float) -> None:
    s = np.array([x, y])
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    lm = LinearMotion(A, np.full((2, 2), 0.00625), 0.125, np.diag([0.1, 0.15]))
    u = np.array([0.1, 0.2])
    np.testing.assert_allclose(lm.F_x(s, u), num_jac(lambda v: lm.f(v, u), s), atol=1e-8)
    np.testing.assert_allclose(
        lm.F_w(s, u), num_jac(lambda w: lm.f(s, u, w), np.zeros(2)), atol=1e-8
    )
    np.testing.assert_allclose(lm.Q(s, u), 0.125**2 * np.diag([0.1, 0.15]), rtol=1e-15)
    ls = LinearSensor(np.array([[1.0, 0.0], [0.0, 2.0]]), np.diag([0.05, 0.075]))
    np.testing.assert_allclose(ls.H(s), num_jac(ls.h, s), atol=1e-7)


def test_models_broadcast_over_a_batch() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 3)) * [5, 5, 1]
    U = rng.normal(size=(5, 2)) * 5
    W = rng.normal(size=(5, 2))
    for name, batch, single in [
        ("f", DD.f(X, U, W), [DD.f(X[i], U[i], W[i]) for i in range(5)]),
        ("F_x", DD.F_x(X, U), [DD.F_x(X[i], U[i]) for i in range(5)]),
        ("Q", DD.Q(X, U), [DD.Q(X[i], U[i]) for i in range(5)]),
        ("h", RB.h(X), [RB.h(X[i]) for i in range(5)]),
        ("H", RB.H(X), [RB.H(X[i]) for i in range(5)]),
    ]:
        # the one-run path uses scalar maths (math.cos), the batch numpy's: equal to round-off
        np.testing.assert_allclose(batch, np.stack(single), rtol=1e-14, atol=1e-14, err_msg=name)


def test_diffdrive_matches_spec_equations() -> None:
    # v = r (u_r + u_l)/2 = 0.5 m/s and omega = (r/L)(u_r - u_l) = 0.05 rad/s (q2a)
    u = np.array([5.075, 4.925])
    v, om = DD.speeds(u)
    assert abs(float(v) - 0.5) < 1e-12
    assert abs(float(om) - 0.05) < 1e-12
    s = np.array([1.0, 2.0, 0.3])
    out = DD.f(s, u, np.array([0.2, -0.1]))
    T = 0.125
    assert out[0] == 1.0 + T * (float(v) + 0.2) * math.cos(0.3)
    assert out[1] == 2.0 + T * (float(v) + 0.2) * math.sin(0.3)
    assert abs(out[2] - (0.3 + T * (float(om) - 0.1))) < 1e-15


def test_range_bearing_residual_wraps_and_singularity_is_reported() -> None:
    nu = RB.residual(np.array([1.0, math.pi - 0.05]), np.array([1.0, -math.pi + 0.05]))
    assert abs(nu[1] - (-0.1)) < 1e-12
    assert RB.singularity(np.array([10.0, 10.0, 0.0])) is not None
    assert RB.singularity(np.array([10.0, 9.0, 0.0])) is None
    z = RB.measure(np.array([10.0, 0.0, 0.0]), np.array([0.0, 3.0]))
    assert -math.pi <= z[1] < math.pi


def _random_cov(rng: np.random.Generator, n: int) -> np.ndarray:
    G = rng.standard_normal((n, n))
    return G @ G.T


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, rate, rate, st.integers(0, 2**32 - 1))
def test_predict_moments_equal_the_generic_formula(
    x: float, y: float, th: float, ur: float, ul: float, seed: int
) -> None:
    # the models' written-out predict equals f(mu, u, 0), F P F^T + F_w Sigma F_w^T
    rng = np.random.default_rng(seed)
    u = np.array([ur, ul])
    A = np.array([[1.0, 0.2], [-0.1, 0.9]])
    B = np.array([[0.3, 0.1], [0.0, 0.5]])
    cases = [
        (DD, np.array([x, y, th])),
        (LinearMotion(A, B, 0.125, np.diag([0.1, 0.15])), np.array([x, y])),
        (LinearMotion(np.eye(2), B, 0.125, np.diag([0.1, 0.15])), np.array([x, y])),
    ]
    for model, mu in cases:
        P = _random_cov(rng, model.n)
        mean, cov = model.predict_moments(mu, P, u)
        F, W = model.F_x(mu, u), model.F_w(mu, u)
        want = F @ P @ F.T + W @ model.noise_cov @ W.T
        np.testing.assert_allclose(mean, model.f(mu, u), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(cov, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        np.testing.assert_array_equal(cov, cov.T)  # exactly symmetric
        assert mean.flags.writeable and cov.flags.writeable


def test_the_compiled_prior_is_the_models_own_formula() -> None:
    """One formula (models/motion.diff_drive_prior) for the one-run path, the numpy batch
    and the compiled lanes: the numba-wrapped copy gives the same bits."""
    numba = pytest.importorskip("numba")
    from beliefsim.engine._vmath import dd_prior
    from beliefsim.models.motion import diff_drive_prior

    @numba.njit(error_model="numpy")
    def lanes(a):  # type: ignore[no-untyped-def]
        out = np.empty((a.shape[0], 9))
        for i in range(a.shape[0]):
            r = dd_prior(a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5], a[i, 6],
                         a[i, 7], a[i, 8], a[i, 9], a[i, 10], a[i, 11], a[i, 12], a[i, 13],
                         a[i, 14], a[i, 15], a[i, 16])  # fmt: skip
            for j in range(9):
                out[i, j] = r[j]
        return out

    args = np.random.default_rng(3).uniform(-2.0, 2.0, (5000, 17))
    want = np.array([diff_drive_prior(*row) for row in args.tolist()])
    np.testing.assert_array_equal(lanes(args), want)  # bit for bit
    batch = np.array(diff_drive_prior(*args.T))  # the numpy batch: arrays in, arrays out
    np.testing.assert_array_equal(batch.T, want)


def _se2_matrix(x: float, y: float, th: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


@settings(max_examples=200, deadline=None)
@given(coord, coord, heading, rate, rate, st.floats(-0.5, 0.5), st.integers(0, 2**32 - 1))
def test_increments_compose_poses_and_their_jacobians(
    x: float, y: float, th: float, dx: float, dy: float, dth: float, seed: int
) -> None:
    """The SE(2) increment model against an independent oracle (the product of the two
    poses' homogeneous matrices, the pose graph's own composition), its Jacobians
    against central differences, and its batch prior against the one-run formula."""
    from beliefsim.models.increments import Increments

    rng = np.random.default_rng(seed)
    S = _random_cov(rng, 3)
    m = Increments(1.0, S)
    s, u = np.array([x, y, th]), np.array([dx, dy, dth])
    T = _se2_matrix(x, y, th) @ _se2_matrix(dx, dy, dth)
    want = np.array([T[0, 2], T[1, 2], math.atan2(T[1, 0], T[0, 0])])
    got = m.f(s, u)
    np.testing.assert_allclose(got[:2], want[:2], rtol=1e-12, atol=1e-9)
    assert abs(math.remainder(got[2] - want[2], 2 * math.pi)) < 1e-12
    F = m.F_x(s, u)
    np.testing.assert_allclose(F, num_jac(lambda v: m.f(v, u), s), rtol=1e-6, atol=1e-7)
    W = m.F_w(s, u)
    np.testing.assert_allclose(W, num_jac(lambda w: m.f(s, u, w), np.zeros(3)), atol=1e-7)
    P = _random_cov(rng, 3)
    mean, cov = m.predict_moments(s, P, u)
    np.testing.assert_allclose(cov, F @ P @ F.T + W @ S @ W.T, rtol=1e-12, atol=1e-12)
    bm, bP = m.moments_entries(
        [np.array([x]), np.array([y]), np.array([th])],
        [[np.array([P[i, j]]) for j in range(3)] for i in range(3)],
        (dx, dy, dth),
    )
    first = np.array([float(np.asarray(v).ravel()[0]) for v in bm])
    np.testing.assert_allclose(first, mean, rtol=1e-13, atol=1e-12)
    got_P = np.array([[float(np.asarray(bP[i][j]).ravel()[0]) for j in range(3)]
                      for i in range(3)])  # fmt: skip
    np.testing.assert_allclose(got_P, cov, rtol=1e-12, atol=1e-12 * np.abs(cov).max())


def test_the_protocol_of_models_written_in_python_is_the_one_the_built_in_models_satisfy() -> None:
    """models.base.OwnMotionModel / OwnMeasurementModel say what a user's class provides;
    every built-in model satisfies them (issue 19), and so do the pendulum example's
    classes (examples/pendulum), while an object missing a method does not."""
    import importlib.util

    from beliefsim.models import OwnMeasurementModel, OwnMotionModel
    from beliefsim.models.compass import Compass
    from beliefsim.models.increments import Increments
    from beliefsim.models.odometry import Augmented, Odometry
    from beliefsim.models.sensors import BearingOnly, RangeOnly
    from beliefsim.models.turn_bias import TurnBiased
    from conftest import ROOT

    dd = DiffDrive(wheel_radius=0.1, wheelbase=0.5, dt=0.1, noise_cov=np.eye(2))
    odo = Odometry(dt=0.1)
    motions = [
        dd, odo, Increments(dt=0.1), TurnBiased(base=odo, walk=1e-6),
        Augmented(base=dd, extra=("bias_0",), walk=(0.0,)),
        LinearMotion(A=np.eye(2), B=np.zeros((2, 0)), dt=1.0, noise_cov=np.eye(2)),
    ]  # fmt: skip
    R2, R1 = np.eye(2), np.eye(1)
    L = np.array([1.0, 2.0])
    sensors = [
        LinearSensor(C=np.eye(2), noise_cov=R2), RangeBearing(L, R2), RangeOnly(L, R1),
        BearingOnly(L, R1), Compass(R1),
    ]  # fmt: skip
    assert all(isinstance(m, OwnMotionModel) for m in motions)
    assert all(isinstance(s, OwnMeasurementModel) for s in sensors)
    spec = importlib.util.spec_from_file_location(
        "pendulum_models", ROOT / "examples" / "pendulum" / "pendulum_models.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert isinstance(mod.Pendulum(), OwnMotionModel)
    assert isinstance(mod.Horizontal(), OwnMeasurementModel)

    class NoJacobian:
        state_names = ("x",)
        noise_cov = np.eye(1)

        def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
            return x

    assert not isinstance(NoJacobian(), OwnMotionModel)


def test_derived_shapes_equal_the_entry_forms_on_a_stack_and_one_state() -> None:
    """The shapes FromEntries / MotionFromEntries derive (models/shapes.py): f, F_x, F_w
    and h, H on a stack (N, n) equal the entry forms on its columns, and on one state the
    same numbers as that state's row of the stack."""
    from beliefsim.models.odometry import Odometry
    from beliefsim.models.turn_bias import TurnBiased

    g = np.random.default_rng(4)
    X = np.column_stack([g.uniform(-5, 5, 50), g.uniform(-5, 5, 50), g.uniform(-3, 3, 50),
                         g.normal(0, 0.01, 50)])  # fmt: skip
    u = np.array([0.3, 0.05])
    for motion, n in ((TurnBiased(base=Odometry(dt=0.1, distance_noise=0.1), walk=1e-6), 4),
                      (DiffDrive(wheel_radius=0.1, wheelbase=0.5, dt=0.1,
                                 noise_cov=np.diag([0.1, 0.01])), 3)):  # fmt: skip
        Xn = X[:, :n]
        cols = [Xn[:, i] for i in range(n)]
        np.testing.assert_array_equal(
            motion.f(Xn, u)[:, 0], motion.f_entries(cols, list(u), None)[0]
        )
        F = motion.F_x(Xn, u)
        Fe = motion.F_entries(cols, list(u))
        for i in range(n):
            for j in range(n):
                np.testing.assert_array_equal(F[:, i, j], np.broadcast_to(Fe[i][j], (50,)))
        for k in (0, 17):
            np.testing.assert_allclose(motion.f(Xn[k], u), motion.f(Xn, u)[k], rtol=1e-15)
            np.testing.assert_allclose(motion.F_x(Xn[k], u), F[k], rtol=1e-15, atol=1e-300)
            np.testing.assert_allclose(motion.F_w(Xn[k], u), motion.F_w(Xn, u)[k], rtol=1e-15)
    sensor = RangeBearing(np.array([1.0, 2.0]), np.eye(2))
    Xp = X[:, :3]
    H = sensor.H(Xp)
    for k in (0, 9):
        np.testing.assert_allclose(sensor.h(Xp[k]), sensor.h(Xp)[k], rtol=1e-15)
        np.testing.assert_allclose(sensor.H(Xp[k]), H[k], rtol=1e-15)
        np.testing.assert_allclose(sensor.h_at(Xp[k], sensor.landmark), sensor.h(Xp)[k], rtol=1e-15)


def test_odometry_jacobians_match_finite_differences() -> None:
    from beliefsim.models.odometry import Odometry

    m = Odometry(0.1, np.eye(2), 0.05, 0.05, 0.01, (1e-3, 1e-3))
    rng = np.random.default_rng(2)
    for _ in range(10):
        x, u = rng.normal(size=3), rng.normal(size=2) * [1, 0.3]
        for J, arg, fn in (
            (m.F_x(x, u), x, lambda a, u=u: m.f(a, u, np.zeros(2))),
            (m.F_w(x, u), np.zeros(2), lambda a, x=x, u=u: m.f(x, u, a)),
        ):
            num = np.empty_like(J)
            for c in range(len(arg)):
                d = np.zeros(len(arg))
                d[c] = 1e-6
                num[:, c] = m.residual(fn(arg + d), fn(arg - d)) / 2e-6
            np.testing.assert_allclose(J, num, atol=1e-7)
    # the noise grows with the distance and the turn, from floors that differ (a swap of
    # the distance's floor and the turn's moves both numbers): the SPEC's
    # s_d^2 = f_d^2 + (a_d d)^2, s_t^2 = f_t^2 + (a_t dtheta)^2 + (k d)^2
    m = Odometry(0.1, np.eye(2), 0.05, 0.05, 0.01, (2e-3, 7e-3))
    s_d, s_t = m.sigmas(np.array([2.0, 0.5]))
    assert s_d == pytest.approx(math.sqrt(2e-3**2 + (0.05 * 2.0) ** 2), rel=1e-14)
    assert s_t == pytest.approx(math.sqrt(7e-3**2 + (0.05 * 0.5) ** 2 + (0.01 * 2.0) ** 2),
                                rel=1e-14)  # fmt: skip
    assert m.sigmas(np.zeros(2)) == pytest.approx((2e-3, 7e-3), rel=1e-14)  # standing still


def test_models_freeze_what_they_are_given_as_float_arrays() -> None:
    """A model takes lists (a scenario file's) and ints and keeps read-only float64 arrays:
    a caller's array changed later does not change the model, and a filter cannot write
    into it (mutants that skipped the freeze survived every numeric test, the values
    being the same). A bad shape names the model's class."""
    from beliefsim.errors import ModelError
    from beliefsim.models.compass import Compass
    from beliefsim.models.sensors import BearingOnly, RangeOnly

    given = np.array([[1, 0], [0, 1]])
    models = {
        "A": LinearMotion(A=given, B=[[1], [0]], dt=1.0, noise_cov=[[1, 0], [0, 2]]),
        "landmark": RangeOnly([1, 2], [[1]]),
        "noise_cov": BearingOnly([1, 2], [[3]]),
        "C": LinearSensor(C=[[1, 0], [0, 2]], noise_cov=[[2, 0], [0, 1]]),
    }
    compass = Compass([[4]])
    for attr, m in models.items():
        v = getattr(m, attr)
        assert isinstance(v, np.ndarray) and v.dtype == np.float64 and not v.flags.writeable
    assert compass.noise_cov.dtype == np.float64 and not compass.noise_cov.flags.writeable
    assert models["A"].B.dtype == np.float64 and models["A"].B.shape == (2, 1)
    assert models["A"].noise_cov.dtype == np.float64 and not models["A"].noise_cov.flags.writeable
    given[0, 0] = 7
    assert models["A"].A[0, 0] == 1.0  # a copy, not the caller's array
    assert models["landmark"].noise_cov.dtype == np.float64
    assert models["landmark"].landmark.tolist() == [1.0, 2.0]
    empty = LinearMotion(A=np.eye(2), B=np.zeros(0), dt=1.0, noise_cov=np.eye(2))
    assert empty.B.shape == (2, 0)  # no input: an empty B of the state's rows
    with pytest.raises(ModelError, match=r"^LinearMotion\.B"):  # a flat B is no empty one
        LinearMotion(A=np.eye(2), B=[1.0, 0.0], dt=1.0, noise_cov=np.eye(2))
    with pytest.raises(ModelError, match=r"^RangeOnly\.landmark: expected 2 numbers"):
        RangeOnly([1, 2, 3], [[1]])
    with pytest.raises(ModelError, match=r"^BearingOnly\.noise_cov: expected shape \(1, 1\)"):
        BearingOnly([1, 2], [[1, 0], [0, 1]])
    with pytest.raises(ModelError, match=r"^Compass\.noise_cov"):
        Compass([[1, 0]])


def test_linear_motion_adds_its_noise_as_the_spec_says() -> None:
    """x_k = A x + B u + dt w (noise on the velocity), or + w itself where noise_cov is the
    per-step Q (``per_step``); without inputs B u is zero. Written here from the SPEC."""
    A = np.array([[1.0, 0.5], [0.0, 1.0]])
    B = np.array([[0.2], [0.1]])
    x, u, w = np.array([1.0, -2.0]), np.array([3.0]), np.array([0.3, -0.4])
    velocity = LinearMotion(A=A, B=B, dt=0.25, noise_cov=np.eye(2))
    per_step = LinearMotion(A=A, B=B, dt=0.25, noise_cov=np.eye(2), per_step=True)
    np.testing.assert_allclose(velocity.f(x, u, w), A @ x + B @ u + 0.25 * w, rtol=1e-15)
    np.testing.assert_allclose(per_step.f(x, u, w), A @ x + B @ u + w, rtol=1e-15)
    free = LinearMotion(A=A, B=np.zeros((2, 0)), dt=0.25, noise_cov=np.eye(2))
    np.testing.assert_allclose(free.f(x, np.zeros(0), w), A @ x + 0.25 * w, rtol=1e-15)
    np.testing.assert_allclose(per_step.Q(x, u), np.eye(2), rtol=1e-15)
    np.testing.assert_allclose(velocity.Q(x, u), 0.25**2 * np.eye(2), rtol=1e-15)


def _landmark_oracle(kind: str, x: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The SPEC's h and H of one state x (5,) and landmark M, written here: range/bearing;
    range with a known bias 0.4, state 3 a bias and state 4 a scale; bearing."""
    dx, dy = M[0] - x[0], M[1] - x[1]
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    b = math.atan2(dy, dx) - x[2]
    b = (b + math.pi) % (2 * math.pi) - math.pi
    if kind == "range_bearing":
        return np.array([r, b]), np.array(
            [[-dx / r, -dy / r, 0, 0, 0], [dy / q, -dx / q, -1, 0, 0]]
        )
    if kind == "range":
        k = 1.0 + x[4]
        return np.array([k * r + 0.4 + x[3]]), np.array([[-k * dx / r, -k * dy / r, 0, 1, r]])
    return np.array([b]), np.array([[dy / q, -dx / q, -1, 0, 0]])


@pytest.mark.parametrize("kind", ["range_bearing", "range", "bearing"])
def test_landmark_sensors_h_at_and_H_at_on_stacks_equal_the_spec(kind: str) -> None:
    """SLAM's h_at and H_at (a landmark as an argument) on one state, a stack of one, a
    stack (N, n) with a landmark each and a stack of particles (N, P, n): every row is
    the SPEC's formula, to 1e-13; on the landmark itself H is not finite, and says so
    without a warning (the filter masks it)."""
    from beliefsim.models import BearingOnly, RangeOnly

    R = np.eye(2) if kind == "range_bearing" else np.eye(1)
    sensor = {
        "range_bearing": lambda: RangeBearing(np.zeros(2), R),
        "range": lambda: RangeOnly(np.zeros(2), R, bias=0.4, bias_state=3, scale_state=4),
        "bearing": lambda: BearingOnly(np.zeros(2), R),
    }[kind]()
    g = np.random.default_rng(8)
    X = np.column_stack([g.normal(0, 5, (12, 2)), g.uniform(-3, 3, 12), g.normal(0, 0.3, 12),
                         g.normal(0, 0.05, 12)])  # fmt: skip
    M = g.normal(0, 5, (12, 2))
    ref = [_landmark_oracle(kind, X[i], M[i]) for i in range(12)]
    h, H = sensor.h_at(X, M), sensor.H_at(X, M)
    m = len(R)
    assert h.shape == (12, m) and H.shape == (12, m, 5)
    hp, Hp = (
        sensor.h_at(X.reshape(3, 4, 5), M.reshape(3, 4, 2)),
        sensor.H_at(X.reshape(3, 4, 5), M.reshape(3, 4, 2)),
    )
    assert hp.shape == (3, 4, m) and Hp.shape == (3, 4, m, 5)
    for i, (hi, Hi) in enumerate(ref):
        np.testing.assert_allclose(h[i], hi, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(H[i], Hi, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(hp.reshape(12, m)[i], hi, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(Hp.reshape(12, m, 5)[i], Hi, rtol=1e-13, atol=1e-13)
        one_h, one_H = sensor.h_at(X[i], M[i]), sensor.H_at(X[i], M[i])
        assert one_h.shape == (m,) and one_H.shape == (m, 5)
        np.testing.assert_allclose(one_h, hi, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(one_H, Hi, rtol=1e-13, atol=1e-13)
        assert sensor.H_at(X[i : i + 1], M[i : i + 1]).shape == (1, m, 5)
    for i in (0, 5):  # a stack of one keeps its axis
        assert sensor.h_at(X[i : i + 1], M[i : i + 1]).shape == (1, m)
    # one robot and many landmarks (an associator's question), many robots and one landmark
    many_lm_h, many_lm_H = sensor.h_at(X[3], M), sensor.H_at(X[3], M)
    many_x_h, many_x_H = sensor.h_at(X, M[3]), sensor.H_at(X, M[3])
    assert many_lm_H.shape == many_x_H.shape == (12, m, 5)
    for i in range(12):
        np.testing.assert_allclose(many_lm_h[i], _landmark_oracle(kind, X[3], M[i])[0], atol=1e-13)
        np.testing.assert_allclose(many_lm_H[i], _landmark_oracle(kind, X[3], M[i])[1], atol=1e-13)
        np.testing.assert_allclose(many_x_h[i], _landmark_oracle(kind, X[i], M[3])[0], atol=1e-13)
        np.testing.assert_allclose(many_x_H[i], _landmark_oracle(kind, X[i], M[3])[1], atol=1e-13)
    on = X.copy()
    on[:, :2] = M  # the robot on its landmark (filterwarnings = error: a warning fails)
    assert not np.isfinite(sensor.H_at(on, M)[:, :, :2]).all(axis=(1, 2)).any()
    assert not np.isfinite(sensor.H_at(on[0], M[0])[:, :2]).all()


def test_linear_motions_checks_say_which_field_and_its_noise_gain_and_q_shape() -> None:
    """LinearMotion's refusals word for word; its F_w is dt I on a velocity noise and I on
    a per-step one (the SPEC's x_k = A x + B u + dt w); Q follows a stack's shape; a dt so
    large that dt^2 Sigma overflows is inf without a warning (the runner reports it)."""
    from beliefsim.errors import ModelError

    I2 = np.eye(2)
    cases = [
        ({"A": np.ones((2, 3))}, "LinearMotion.A: expected a square matrix, got shape (2, 3)"),
        ({"noise_cov": np.eye(3)}, "LinearMotion.noise_cov: expected shape (2, 2), got (3, 3)"),
        ({"state_names": ("x",)}, "LinearMotion.state_names: expected 2 names"),
        ({"B": np.ones((3, 1))}, "LinearMotion.B: expected shape (2, nu), got (3, 1)"),
    ]
    for change, says in cases:
        kw = {"A": I2, "B": np.zeros((2, 1)), "dt": 0.5, "noise_cov": I2} | change
        with pytest.raises(ModelError) as info:
            LinearMotion(**kw)  # type: ignore[arg-type]
        assert str(info.value) == says
    x = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    vel = LinearMotion(A=I2, B=np.zeros((2, 1)), dt=0.5, noise_cov=I2)
    step = LinearMotion(A=I2, B=np.zeros((2, 1)), dt=0.5, noise_cov=I2, per_step=True)
    np.testing.assert_array_equal(vel.F_w(x[0], np.zeros(1)), 0.5 * I2)
    np.testing.assert_array_equal(step.F_w(x[0], np.zeros(1)), I2)
    assert vel.Q(x, np.zeros(1)).shape == (3, 2, 2)
    assert vel.Q(x.reshape(3, 1, 2), np.zeros(1)).shape == (3, 1, 2, 2)
    np.testing.assert_array_equal(vel.Q(x, np.zeros(1))[1], 0.25 * I2)
    # dt^2 = 1e308 is a float; times 10 it overflows in numpy's product
    huge = LinearMotion(A=I2, B=np.zeros((2, 1)), dt=1e154, noise_cov=10.0 * I2)
    assert np.isinf(huge.Q(x[0], np.zeros(1))[0, 0])


def test_augmented_states_walk_each_with_its_own_variance_and_noise_column() -> None:
    """Two extra states after an odometry's pose: Q's extra block is diag(q_i dt), each
    extra state's noise is its own column of F_w, the noise covariance is read-only, a
    walk of the wrong length is refused word for word, and standing still is base's."""
    from beliefsim.errors import ModelError
    from beliefsim.models.odometry import Augmented, Odometry
    from beliefsim.models.turn_bias import TurnBiased

    base = Odometry(dt=0.25, distance_noise=0.1)
    aug = Augmented(base=base, extra=("b", "s"), walk=(0.04, 0.09))
    S = aug.noise_cov
    np.testing.assert_array_equal(S[2:, 2:], np.diag([0.04 * 0.25, 0.09 * 0.25]))
    np.testing.assert_array_equal(S[:2, 2:], 0.0)
    assert not S.flags.writeable
    x = np.array([1.0, 2.0, 0.3, 0.5, -0.2])
    W = aug.F_w(x, np.array([0.4, 0.1]))
    np.testing.assert_array_equal(W[3:, 2:], np.eye(2))
    np.testing.assert_array_equal(W[3:, :2], 0.0)
    nxt = aug.f(x, np.array([0.4, 0.1]), np.array([0.0, 0.0, 0.01, -0.02]))
    np.testing.assert_allclose(nxt[3:], [0.51, -0.22], rtol=0, atol=1e-15)
    with pytest.raises(ModelError) as info:
        Augmented(base=base, extra=("b",), walk=(0.1, 0.2))
    assert str(info.value) == "Augmented.walk: expected one variance per extra state"
    assert aug.standing(np.array([0.0, 0.0])) is False  # odometry has no standing rule
    turn = TurnBiased(base=Odometry(dt=0.1, distance_noise=0.1), walk=1e-6, still_below=0.05)
    both = Augmented(base=turn, extra=("r",), walk=(0.01,))
    assert both.standing(np.array([0.001, 0.0])) is True
    assert both.standing(np.array([0.1, 0.0])) is False


def test_stack_moments_is_f_p_ft_plus_q_for_each_run() -> None:
    """The EKF prior of a model without closed-form entries (stack_moments), per run,
    against F P F^T + Q formed here from the model's own F_x and Q."""
    from beliefsim.models.odometry import Odometry, stack_moments

    m = Odometry(dt=0.1, distance_noise=0.1, turn_noise=0.05, floor=(0.01, 0.02))
    g = np.random.default_rng(2)
    X = g.normal(size=(4, 3))
    A = g.normal(size=(4, 3, 3)) * 0.1
    P = A @ A.swapaxes(1, 2) + 0.01 * np.eye(3)
    u = np.array([0.5, 0.2])
    out = stack_moments(m, [X[:, i] for i in range(3)], [[P[:, i, j] for j in range(3)]
                                                          for i in range(3)], u)  # fmt: skip
    for k in range(4):
        F, Q = m.F_x(X[k], u), m.Q(X[k], u)
        ref = F @ P[k] @ F.T + Q
        got = np.array([[np.broadcast_to(out[i][j], (4,))[k] for j in range(3)] for i in range(3)])
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)


def test_a_landmark_sensors_singularity_names_the_range() -> None:
    from beliefsim.models import BearingOnly, RangeOnly

    s = RangeBearing(np.array([3.0, -2.0]), np.eye(2))
    x = np.array([3.0000003, -2.0000004, 0.0])
    assert s.singular_reason(x) == ("estimate within 1e-06 m of the landmark (range 5e-07 m):"
                                    " bearing undefined")  # fmt: skip
    r = RangeOnly(np.array([3.0, -2.0]), np.eye(1))
    assert r.singular_reason(x).endswith("(range 5e-07 m): range gradient undefined")
    b = BearingOnly(np.array([3.0, -2.0]), np.eye(1))
    assert b.singular_reason(x).endswith("bearing undefined")


@pytest.mark.parametrize("kind", ["range_bearing", "range", "bearing"])
def test_a_landmark_sensors_H_on_one_state_and_a_stack_is_the_spec(kind: str) -> None:
    """H (the sensor's own landmark) for a state (n,), a stack of one (1, n) and a stack
    (N, n): the SPEC's formula at each; at the landmark it is not finite, without a
    warning."""
    from beliefsim.models import BearingOnly, RangeOnly

    lm = np.array([2.0, -1.0])
    sensor = {
        "range_bearing": lambda: RangeBearing(lm, np.eye(2)),
        "range": lambda: RangeOnly(lm, np.eye(1), bias=0.4, bias_state=3, scale_state=4),
        "bearing": lambda: BearingOnly(lm, np.eye(1)),
    }[kind]()
    g = np.random.default_rng(9)
    X = np.column_stack([g.normal(0, 5, (6, 3)), g.normal(0, 0.1, (6, 2))])
    H = sensor.H(X)
    m = 2 if kind == "range_bearing" else 1
    assert H.shape == (6, m, 5) and sensor.H(X[:1]).shape == (1, m, 5)
    for k in range(6):
        h_ref, H_ref = _landmark_oracle(kind, X[k], lm)
        np.testing.assert_allclose(H[k], H_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(sensor.H(X[k]), H_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(sensor.H(X[k : k + 1])[0], H_ref, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(sensor.h(X[k]), h_ref, rtol=1e-13, atol=1e-13)
    H3 = sensor.H(X.reshape(2, 3, 5))  # a stack of any depth
    assert H3.shape == (2, 3, m, 5)
    np.testing.assert_array_equal(H3.reshape(6, m, 5), H)
    on = X.copy()
    on[:, :2] = lm
    assert not np.isfinite(sensor.H(on)[:, :, :2]).all()
    assert not np.isfinite(sensor.H(on[0])[:, :2]).all()


def test_range_bearings_inverse_observation_is_the_spec_with_its_jacobians() -> None:
    """RangeBearing.place: M = p + r (cos(theta + b), sin(theta + b)) for a state (n,) and
    a stack (N, n) with a fourth state it does not read; G_x and G_z against central
    differences of that formula written here, to 1e-8."""

    def M_of(x: np.ndarray, z: np.ndarray) -> np.ndarray:
        a = x[2] + z[1]
        return np.array([x[0] + z[0] * math.cos(a), x[1] + z[0] * math.sin(a)])

    s = RangeBearing(np.zeros(2), np.eye(2))
    g = np.random.default_rng(12)
    X = np.column_stack([g.normal(0, 4, (5, 2)), g.uniform(-3, 3, 5), g.normal(0, 1, 5)])
    Z = np.column_stack([g.uniform(0.5, 9, 5), g.uniform(-3, 3, 5)])
    M, Gx, Gz = s.place(X, Z)
    assert M.shape == (5, 2) and Gx.shape == (5, 2, 4) and Gz.shape == (5, 2, 2)
    h = 1e-6
    for k in range(5):
        np.testing.assert_allclose(M[k], M_of(X[k], Z[k]), rtol=0, atol=1e-13)
        num_x = np.column_stack([(M_of(X[k] + e, Z[k]) - M_of(X[k] - e, Z[k])) / (2 * h)
                                 for e in h * np.eye(4)])  # fmt: skip
        num_z = np.column_stack([(M_of(X[k], Z[k] + e) - M_of(X[k], Z[k] - e)) / (2 * h)
                                 for e in h * np.eye(2)])  # fmt: skip
        np.testing.assert_allclose(Gx[k], num_x, rtol=0, atol=1e-8)
        np.testing.assert_allclose(Gz[k], num_z, rtol=0, atol=1e-8)
        one = s.place(X[k], Z[k])
        np.testing.assert_allclose(one[0], M[k], rtol=0, atol=0)
        np.testing.assert_allclose(one[1], Gx[k], rtol=0, atol=0)


def test_motion_jacobians_and_noise_follow_a_stack_of_inputs() -> None:
    """F_w for a stack of one state keeps its axis; one state with a stack of inputs gives
    a stack (the shapes broadcast); the odometry's noise sigmas on a stack of inputs are
    each row's."""
    from beliefsim.models.odometry import Odometry

    dd = DiffDrive(wheel_radius=0.1, wheelbase=0.5, dt=0.1, noise_cov=np.diag([0.1, 0.01]))
    x = np.array([1.0, 2.0, 0.3])
    U = np.array([[1.0, 2.0], [3.0, 1.0], [0.5, 0.5], [2.0, 0.0]])
    assert dd.F_w(x[None], U[0]).shape == (1, 3, 2)
    W, F = dd.F_w(x, U), dd.F_x(x, U)
    assert W.shape == (4, 3, 2) and F.shape == (4, 3, 3)
    for k in range(4):
        np.testing.assert_array_equal(W[k], dd.F_w(x, U[k]))
        np.testing.assert_array_equal(F[k], dd.F_x(x, U[k]))
    odo = Odometry(dt=0.1, distance_noise=0.1, turn_noise=0.05, turn_per_metre=0.02,
                   floor=(0.01, 0.02))  # fmt: skip
    sd, st = odo.sigmas(U)
    for k in range(4):
        one = odo.sigmas(U[k])
        assert sd[k] == one[0] and st[k] == one[1]
    assert sd[1] == math.sqrt(0.01**2 + (0.1 * 3.0) ** 2)
