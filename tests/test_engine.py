"""The batched engine against the one-run path, and its entry algebra against numpy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beliefsim import entries as en
from beliefsim.engine.batch import run_chunk
from beliefsim.scenarios import load
from beliefsim.sim import run

ON_LANDMARK = [
    "initial.state=[10.0, 10.0, 0.0]",
    "control.u_r=0.0",
    "control.u_l=0.0",
    "steps=80",
]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    d = np.abs(a - b) / np.maximum(1.0, np.abs(b))
    return float(d[np.isfinite(d)].max(initial=0.0))


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("q1", []),
        ("q2a", []),
        ("q2b", []),
        ("q2b", ["filter.process_noise_scale=0.1", "filter.measurement_noise_scale=3"]),
        ("q2b", ON_LANDMARK),
        ("q2a", ["initial.cov=[[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.001]]"]),
    ],
)
def test_run_i_of_a_batch_equals_the_one_run_path(name: str, overrides: list[str]) -> None:
    sc = load(name, overrides)
    seeds = np.array([3, 99, 2**63 + 12345], dtype=np.uint64)
    ch = run_chunk(sc, seeds, keep=True)
    for r, seed in enumerate(seeds.tolist()):
        rec = run(sc.with_seed(int(seed)))
        ends = rec.step_end()
        # the truth is the same arithmetic on the same draws: bit for bit
        np.testing.assert_array_equal(ch.kept["truth"][r], rec.truth[ends])
        assert _rel(ch.kept["mean"][r], rec.mean[ends]) < 1e-12
        assert _rel(ch.kept["cov"][r], rec.cov[ends]) < 1e-12
        a, b = ch.kept["nees"][r], rec.nees[ends]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))  # undefined at the same steps
        assert _rel(a, b) < 1e-10
        nis = rec.nis[rec.updates()]
        np.testing.assert_array_equal(np.isnan(ch.kept["nis"][r]), np.isnan(nis))
        if np.isfinite(nis).any():
            assert _rel(ch.kept["nis"][r], nis) < 1e-10
        assert ch.run_skipped[r] == len(rec.skipped)


def test_landmark_skips_are_counted_without_nan() -> None:
    ch = run_chunk(load("q2b", ON_LANDMARK), np.arange(4, dtype=np.uint64), keep=True)
    assert (ch.run_skipped == 10).all()
    assert np.isfinite(ch.kept["mean"]).all() and np.isfinite(ch.kept["cov"]).all()


def _random_spd(rng: np.random.Generator, n: int, N: int) -> np.ndarray:
    G = rng.standard_normal((N, n, n))
    return G @ G.transpose(0, 2, 1) + 0.1 * np.eye(n)


def _entries(M: np.ndarray) -> en.Mat:
    return [
        [np.ascontiguousarray(M[:, i, j]) for j in range(M.shape[2])] for i in range(M.shape[1])
    ]


def _stack(E: en.Mat, N: int) -> np.ndarray:
    return np.stack([np.stack([np.broadcast_to(e, (N,)) for e in row], -1) for row in E], -2)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_entry_algebra_matches_numpy(n: int) -> None:
    rng = np.random.default_rng(n)
    N = 64
    A = rng.standard_normal((N, n, n))
    P = _random_spd(rng, n, N)
    e = rng.standard_normal((N, n))
    np.testing.assert_allclose(_stack(en.matmul(_entries(A), _entries(P)), N), A @ P, rtol=1e-12)
    cong = _stack(en.congruence(_entries(A), _entries(P)), N)
    np.testing.assert_allclose(cong, A @ P @ A.transpose(0, 2, 1), rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(cong, cong.transpose(0, 2, 1))
    L, ok = en.cholesky(_entries(P))
    assert np.all(ok)
    np.testing.assert_allclose(_stack(L, N), np.linalg.cholesky(P), rtol=1e-11, atol=1e-12)
    y = en.forward(L, list(e.T))
    x = en.backward(L, y)
    np.testing.assert_allclose(np.stack(x, -1), np.linalg.solve(P, e[..., None])[..., 0], rtol=1e-9)
    q, ok = en.ldl_quadratic(_entries(P), list(e.T), 1e-12)
    want = np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])
    np.testing.assert_allclose(q, want, rtol=1e-10)
    # constants: a float-only computation stays float (computed once for the batch)
    Pc = en.const_mat(P[0])
    out = en.congruence(en.const_mat(A[0]), Pc)
    assert all(isinstance(v, float) for row in out for v in row)
    np.testing.assert_allclose(np.array(out), A[0] @ P[0] @ A[0].T, rtol=1e-12)


def test_cholesky_flags_what_is_not_positive_definite() -> None:
    S = np.array([[[1.0, 0.0], [0.0, 1.0]], [[1.0, 2.0], [2.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]]])
    L, ok = en.cholesky(_entries(S))
    np.testing.assert_array_equal(ok, [True, False, False])
    assert all(np.isfinite(v).all() for row in L for v in row)
    _, ok = en.ldl_quadratic(_entries(S), [np.ones(3), np.ones(3)], 1e-12)
    np.testing.assert_array_equal(ok, [True, False, False])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 2**64 - 1), min_size=1, max_size=8), st.integers(0, 6))
def test_vectorised_seeding_equals_numpy(seeds: list[int], child: int) -> None:
    # the engine's streams are numpy's SeedSequence(seed).spawn(...)[child] -> PCG64, exactly
    from beliefsim.engine.seeding import StreamFactory, pcg64_states

    states = pcg64_states(np.array(seeds, dtype=np.uint64), child)
    factory = StreamFactory()
    for s, state in zip(seeds, states, strict=True):
        ref = np.random.PCG64(np.random.SeedSequence(s).spawn(child + 1)[child])
        assert (ref.state["state"]["state"], ref.state["state"]["inc"]) == state
        a = factory.use(state).standard_normal(7)
        np.testing.assert_array_equal(a, np.random.Generator(ref).standard_normal(7))


def test_compiled_normals_are_numpys_to_the_bit() -> None:
    # numpy's PCG64 + ziggurat, compiled; tables read from the installed numpy.
    # 4 M draws per seed pass through the tail (strip 0) about a thousand times
    # and through the wedges tens of thousands of times.
    pytest.importorskip("numba")
    from beliefsim.engine import _rng

    ki, wi, fi, r_tail, inv_r = _rng.ziggurat_tables()
    assert ki[1] == 0 and fi[0] == 1.0 and 3.65 < r_tail < 3.66
    for seed in (0, 2**63 + 5):
        ss = np.random.SeedSequence(seed).spawn(4)[3]
        words = ss.generate_state(4, np.uint64).reshape(1, 4)
        ref = np.random.Generator(np.random.PCG64(ss)).standard_normal(4_000_000)
        got = np.empty_like(ref)
        _rng.fill_normals(words, 0, got, ki, wi, fi, r_tail, inv_r)
        np.testing.assert_array_equal(got.view(np.uint64), ref.view(np.uint64))
        assert np.sum(np.abs(ref) > r_tail) > 500  # the tail was exercised


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_compiled_draws_equal_the_engines_draws(name: str) -> None:
    pytest.importorskip("numba")
    from beliefsim.engine.draws import draw_chunk
    from beliefsim.engine.fast import draw_chunk_fast

    sc = load(name, ["steps=120"])
    seeds = np.random.SeedSequence(7).generate_state(1500, np.uint64)  # 2 blocks, one short
    ref = draw_chunk(sc, seeds)
    got = draw_chunk_fast(sc, seeds)
    for a, b in [(ref.e0, got.e0), (ref.w, got.w), (ref.z[0], got.z[0])]:
        assert a.shape == b.shape
        np.testing.assert_array_equal(b.view(np.uint64), a.view(np.uint64))


def test_the_written_out_ldl_is_the_generic_one_bit_for_bit() -> None:
    g = np.random.default_rng(3)
    A = g.standard_normal((500, 3, 3))
    Pm = A @ A.transpose(0, 2, 1)
    Pm[:50, 2] = 0.0  # singular: the pivot rule flags them
    Pm[:50, :, 2] = 0.0
    P = [[Pm[:, i, j].copy() for j in range(3)] for i in range(3)]
    e = [g.standard_normal(500) for _ in range(3)]
    q3, ok3 = en._ldl_quadratic3(P, e, 1e-12)
    q, ok = en._ldl_quadratic_loop(P, e, 1e-12)
    np.testing.assert_array_equal(ok3, ok)
    np.testing.assert_array_equal(np.asarray(q3).view(np.uint64), np.asarray(q).view(np.uint64))
    assert not ok3[:50].any() and ok3[50:].all()


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_kernels_drawing_their_own_noise_equal_reading_it(name: str) -> None:
    # mode 1 of the lane kernels (each lane draws from its own streams) against
    # mode 0 (the same normals drawn beforehand): every statistic, to the bit
    pytest.importorskip("numba")
    import dataclasses

    from beliefsim.engine import fast
    from beliefsim.engine.draws import draw_chunk

    sc = load(name, ["steps=200"])
    assert fast.fuses(sc)
    seeds = np.random.SeedSequence(11).generate_state(1300, np.uint64)
    drawn = fast.filter_chunk_fast(sc, draw_chunk(sc, seeds), seeds, 5)
    fused = fast.run_chunk_fused(sc, seeds, 5)
    for f in dataclasses.fields(drawn):
        if f.name != "kept":
            a, b = np.asarray(getattr(drawn, f.name)), np.asarray(getattr(fused, f.name))
            np.testing.assert_array_equal(a, b, err_msg=f.name)


def test_a_wrong_ziggurat_table_is_caught_before_use() -> None:
    pytest.importorskip("numba")
    from beliefsim.engine import _rng

    ki, wi, fi, r_tail, inv_r = _rng.ziggurat_tables()
    bad = wi.copy()
    bad[77] = np.nextafter(bad[77], 1.0)  # one ulp in one strip
    with pytest.raises(_rng.GeneratorMismatch, match="standard_normal differs"):
        _rng._check((ki, bad, fi, r_tail, inv_r))


def test_the_generated_forms_are_what_the_generator_writes() -> None:
    """engine/_forms.py is generated from entries (python -m beliefsim.engine._trace):
    the committed file must be what the generator writes from today's formulas."""
    from beliefsim.engine import _trace

    assert _trace.FORMS_FILE.read_text(encoding="utf-8") == _trace.generate(), (
        "engine/_forms.py is stale: run python -m beliefsim.engine._trace"
    )


def test_the_compiled_update_is_the_batchs_own_formula() -> None:
    """The lanes' Kalman update (engine/_vmath.kalman_update_3x2, generated from
    entries.kalman_update) gives the numpy batch's bits: mean, covariance, NIS and the
    mask, with S not positive definite and unusable lanes keeping their prior. The wrap
    of the heading is a parameter of the form: the lanes pass their select form, which
    this test passes to the batch too (it is within an ulp of pi of angles.wrap)."""
    numba = pytest.importorskip("numba")
    from beliefsim.engine._vmath import kalman_update_3x2

    def wrap_near(x: np.ndarray) -> np.ndarray:  # _vmath.wrap_v on arrays
        two_pi = 2.0 * np.pi
        y = np.where(x >= np.pi, x - two_pi, x)
        y = np.where(y < -np.pi, y + two_pi, y)
        g = x - two_pi * np.floor((x + np.pi) / two_pi)
        g = np.where(g >= np.pi, g - two_pi, g)
        g = np.where(g < -np.pi, g + two_pi, g)
        return np.where(np.abs(x) < 3.0 * np.pi, y, g)

    @numba.njit(error_model="numpy")
    def lanes(M, P, nu, H, R, usable):  # type: ignore[no-untyped-def]
        out = np.empty((M.shape[0], 10))
        ok = np.empty(M.shape[0], dtype=np.bool_)
        for i in range(M.shape[0]):
            r = kalman_update_3x2(
                M[i, 0], M[i, 1], M[i, 2], P[i, 0, 0], P[i, 0, 1], P[i, 0, 2], P[i, 1, 1],
                P[i, 1, 2], P[i, 2, 2], nu[i, 0], nu[i, 1], H[i, 0, 0], H[i, 0, 1], H[i, 0, 2],
                H[i, 1, 0], H[i, 1, 1], H[i, 1, 2], R[0, 0], R[0, 1], R[1, 0], R[1, 1], usable[i],
            )  # fmt: skip
            out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = r[0], r[1], r[2], r[3], r[4]
            out[i, 5], out[i, 6], out[i, 7], out[i, 8], out[i, 9] = r[5], r[6], r[7], r[8], r[9]
            ok[i] = r[10]
        return out, ok

    g = np.random.default_rng(11)
    N = 3000
    A = g.standard_normal((N, 3, 3))
    P = A @ A.transpose(0, 2, 1) + 0.01 * np.eye(3)
    H = g.standard_normal((N, 2, 3))
    H[:1000, :, 2] = [0.0, -1.0]  # a range/bearing Jacobian's structure
    H[2000:2300] = 0.0  # S = R: fine; with R negative below, not positive definite
    M = g.uniform(-1.0, 1.0, (N, 3))
    nu = 0.1 * g.standard_normal((N, 2))
    usable = g.random(N) > 0.1
    for R in (np.array([[0.2, 0.01], [0.01, 0.05]]), np.array([[-0.2, 0.0], [0.0, 0.05]])):
        out, ok = lanes(M, P, nu, H, R, usable)
        col = lambda a: [a[:, i].copy() for i in range(a.shape[1])]  # noqa: E731
        mean, Pn, nis, ok_a = en.kalman_update(
            col(M), [col(P[:, i]) for i in range(3)], col(nu),
            [col(H[:, i]) for i in range(2)], en.const_mat(R), usable, (False, False, True),
            wrap_near,
        )  # fmt: skip
        np.testing.assert_array_equal(ok, ok_a)
        assert ok.any() and not ok.all()
        want = np.stack([*mean, Pn[0][0], Pn[0][1], Pn[0][2], Pn[1][1], Pn[1][2], Pn[2][2],
                         np.where(ok_a, nis, 0.0)], axis=1)  # fmt: skip
        out[:, 9] = np.where(ok, out[:, 9], 0.0)
        np.testing.assert_array_equal(out, want)  # bit for bit


def test_the_compiled_range_bearing_is_the_models_own_formula() -> None:
    """The lanes' range/bearing (engine/_vmath.range_bearing, generated from
    RangeBearing's batch forms) against those forms on arrays: H and the singularity
    the same bits; range and bearing within the lanes' hypot (sqrt of the squares),
    atan2 (2 ulp) and wrap (an ulp of pi) of numpy's: a few ulps of pi."""
    numba = pytest.importorskip("numba")
    from beliefsim.engine._vmath import range_bearing
    from beliefsim.models.sensors import RangeBearing

    @numba.njit(error_model="numpy")
    def lanes(L, X):  # type: ignore[no-untyped-def]
        out = np.empty((X.shape[0], 8))
        sing = np.empty(X.shape[0], dtype=np.bool_)
        for i in range(X.shape[0]):
            r = range_bearing(L[0], L[1], X[i, 0], X[i, 1], X[i, 2])
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = r[0], r[1], r[2], r[3]
            out[i, 4], out[i, 5], out[i, 6], out[i, 7] = r[4], r[5], r[6], r[7]
            sing[i] = r[8]
        return out, sing

    g = np.random.default_rng(2)
    L = np.array([10.0, 10.0])
    X = np.column_stack([g.uniform(-5, 25, 4000), g.uniform(-5, 25, 4000), g.uniform(-3, 3, 4000)])
    X[:10, :2] = L + 1e-8 * g.standard_normal((10, 2))  # on the landmark: singular
    got, sing = lanes(L, X)
    model = RangeBearing(L, np.eye(2))
    x = [X[:, i].copy() for i in range(3)]
    h, H, want_sing = model.h_entries(x), model.H_entries(x), model.singular_entries(x)
    np.testing.assert_array_equal(sing, want_sing)
    assert sing[:10].all() and not sing[10:].any()
    ok = ~sing
    for c, w in enumerate([*H[0], *H[1]]):
        np.testing.assert_array_equal(got[ok, 2 + c], np.broadcast_to(w, (4000,))[ok])
    np.testing.assert_allclose(got[:, 0], h[0], rtol=4e-16)
    np.testing.assert_allclose(got[ok, 1], h[1][ok], rtol=0, atol=4e-15)  # ulps of pi


def test_the_compiled_diff_drive_prior_is_the_models_own_formula() -> None:
    """The lanes' EKF prior (engine/_vmath.dd_prior, traced from
    models.motion.diff_drive_prior) against that function on arrays: the same bits (pure
    arithmetic, no maths of its own, so nothing may differ)."""
    numba = pytest.importorskip("numba")
    from beliefsim.engine._vmath import dd_prior
    from beliefsim.models.motion import diff_drive_prior

    @numba.njit(error_model="numpy")
    def lanes(S, T, sv, svw, sw):  # type: ignore[no-untyped-def]
        out = np.empty((S.shape[0], 9))
        for i in range(S.shape[0]):
            r = dd_prior(S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5], S[i, 6],
                         S[i, 7], S[i, 8], S[i, 9], S[i, 10], T, S[i, 11], S[i, 12],
                         sv, svw, sw)  # fmt: skip
            for j in range(9):
                out[i, j] = r[j]
        return out

    g = np.random.default_rng(8)
    S = g.standard_normal((3000, 13))
    th = g.uniform(-3, 3, 3000)
    S[:, 2], S[:, 3], S[:, 4] = th, np.cos(th), np.sin(th)
    got = lanes(S, 0.1, 0.02, 0.003, 0.05)
    want = diff_drive_prior(*(S[:, i] for i in range(11)), 0.1, S[:, 11], S[:, 12],
                            0.02, 0.003, 0.05)  # fmt: skip
    for j in range(9):
        np.testing.assert_array_equal(got[:, j], want[j])
