"""The stage blocks' PSD projection in csqp.c (Householder tridiagonalisation and implicit QL,
`eig_sym`; Jacobi where QL does not converge) against numpy's eigh, on the matrices it meets
and on the hard cases of an eigen-solver: rank-deficient (a redundant arm's stage Hessian),
indefinite, repeated eigenvalues, diagonal, zero, 1 x 1, and the largest block size; and the
stage layout's condensed Hessian (`condense_stages`, factored as W_j' W_j) against the plain
sum of S_j' proj(H_j) S_j."""

import ctypes
import subprocess

import numpy as np
import pytest

from mjnmpc.control.backends.condensed_codegen import CFLAGS, CSQP_SOURCE, compiler

STUBS = """
typedef long long int casadi_int;
int nmpc_eval(const double** a, double** r, casadi_int* iw, double* w, int m) { return 0; }
int nmpc_eval_work(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return 0; }
int nmpc_fg(const double** a, double** r, casadi_int* iw, double* w, int m) { return 0; }
int nmpc_fg_work(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return 0; }
"""
MAXN = 36  # a 7-joint arm's Nc = 5 (the condensing test); the eigen tests' largest block


@pytest.fixture(scope="module")
def dll(tmp_path_factory):
    """csqp.c compiled alone (stubs for the generated functions), at -O3 -march=native as the
    solver's libraries are."""
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler")
    tmp = tmp_path_factory.mktemp("csqp")
    (tmp / "stubs.c").write_text(STUBS)
    lib = tmp / "csqp.so"
    cmd = [cc, *CFLAGS, f"-DMJNMPC_MAXN={MAXN}", str(CSQP_SOURCE)]
    subprocess.run([*cmd, str(tmp / "stubs.c"), "-o", str(lib), "-lm"], check=True)
    return ctypes.CDLL(str(lib))


@pytest.fixture(scope="module")
def project(dll):
    """mjnmpc_project_psd_stage: h projected as the stage blocks are."""
    fn = dll.mjnmpc_project_psd_stage
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_double]
    fn.restype = ctypes.c_int

    def run(h: np.ndarray, floor: float = 0.0) -> np.ndarray:
        a = np.ascontiguousarray(h, dtype=float).copy()
        assert fn(a.shape[0], a.ctypes.data, floor) == 0
        return a

    return run


def _expected(h: np.ndarray, floor: float) -> np.ndarray:
    lam, vec = np.linalg.eigh(h)
    top = max(float(np.abs(lam).max()), 1e-12)
    return (vec * np.maximum(lam, floor * top)) @ vec.T


def _cases(rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    for n in (1, 2, 3, 4, 7, 12, MAXN):
        a = rng.normal(size=(n, n))
        out.append(a + a.T)  # indefinite
        j = rng.normal(size=(min(3, n), n))
        out.append(j.T @ j + 1e-3 * (a + a.T))  # a redundant arm's stage Hessian: rank 3 + a bit
        out.append(j.T @ j)  # PSD, rank-deficient
        out.append(np.diag(rng.normal(size=n)))  # already diagonal
        out.append(np.eye(n) * 2.5)  # one eigenvalue, n times
        out.append(np.zeros((n, n)))
        q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        out.append((q * np.repeat([-1.0, 1e-9, 3.0], n)[:n]) @ q.T)  # clusters, one near 0
    return out


@pytest.mark.parametrize("floor", [0.0, 1e-9])
def test_stage_projection_equals_numpy(project, floor):
    """V max(lambda, floor max|lambda|) V^T to 1e-12 of the matrix's scale, symmetric, PSD."""
    rng = np.random.default_rng(5)
    for h in _cases(rng):
        got, want = project(h, floor), _expected(h, floor)
        scale = max(1.0, float(np.abs(h).max()))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(got, got.T)
        assert np.linalg.eigvalsh(got).min() >= -1e-12 * scale


def test_stage_projection_keeps_a_positive_definite_block(project):
    """A positive definite block is its own projection (to rounding)."""
    rng = np.random.default_rng(6)
    for n in (4, 7):
        a = rng.normal(size=(n, n))
        h = a @ a.T + n * np.eye(n)
        np.testing.assert_allclose(project(h), h, rtol=0, atol=1e-12 * np.abs(h).max())


def _condense_expected(s, hq, hspeed, projected=True):
    """sum_j S_j' proj(H_j) S_j (or S_j' H_j S_j) (+ the speed Hessian) + the Levenberg term,
    as written."""
    ns, nq, n = s.shape
    block = (lambda b: _expected(b, 0.0)) if projected else (lambda b: b)
    h = sum(s[j].T @ block(hq[j]) @ s[j] for j in range(ns))
    if hspeed is not None:
        h = h + hspeed
    return h + (1e-9 * max(float(np.trace(h)) / n, 1e-12) + 1e-12) * np.eye(n)


@pytest.mark.parametrize(("nq", "nc", "ns"), [(4, 5, 5), (7, 5, 10), (3, 5, 8), (7, 2, 3)])
@pytest.mark.parametrize("speed", [False, True])
@pytest.mark.parametrize("projected", [True, False])
def test_condensed_stage_hessian_equals_the_plain_sum(dll, nq, nc, ns, speed, projected):
    """condense_stages (a Cholesky factor or the eigenvectors of each block, rows of W_j, the
    upper triangle accumulated and mirrored) equals the plain sum over stages of
    S_j' proj(H_j) S_j, and condense_stages_plain that of S_j' H_j S_j, to 1e-12 of its scale:
    causal S_j (move c acts from stage c on, the later columns zero, some stages held at the
    last move), blocks indefinite, rank-deficient, zero or positive definite; the result
    exactly symmetric."""
    fn = dll.mjnmpc_condense_stages
    fn.argtypes = [ctypes.c_int] * 3 + [ctypes.c_void_p] * 4 + [ctypes.c_int]
    fn.restype = ctypes.c_int
    rng = np.random.default_rng(nq * 100 + nc * 10 + ns)
    n = nq * nc
    assert n <= MAXN
    for trial in range(6):
        s = np.zeros((ns, nq, n))
        for j in range(ns):
            ncol = nq * min(j + 1, nc)  # causality: moves after stage j do not reach it
            s[j, :, :ncol] = rng.normal(size=(nq, ncol))
        hq = []
        for j in range(ns):
            a = rng.normal(size=(nq, nq))
            jj = rng.normal(size=(min(3, nq), nq))
            hq.append(
                [
                    a + a.T,
                    jj.T @ jj,
                    jj.T @ jj - 1e-3 * np.eye(nq),
                    np.zeros((nq, nq)),
                    a @ a.T + np.eye(nq),
                ][(j + trial) % 5]
            )
        hq = np.array(hq)
        hspeed = None
        if speed:
            b = rng.normal(size=(n, n))
            hspeed = b @ b.T
        # csqp.c's layouts: S stacked (nq ns) x n column-major, the blocks nq x (nq ns)
        s_buf = np.asfortranarray(s.reshape(ns * nq, n)).ravel(order="F")
        hq_buf = np.ascontiguousarray(hq.reshape(ns * nq, nq)).ravel()
        hs_buf = None if hspeed is None else np.ascontiguousarray(hspeed).ravel()
        out = np.zeros(n * n)
        rc = fn(
            n,
            nq,
            ns,
            s_buf.ctypes.data,
            hq_buf.ctypes.data,
            None if hs_buf is None else hs_buf.ctypes.data,
            out.ctypes.data,
            int(projected),
        )
        assert rc == 0
        got = out.reshape(n, n)
        want = _condense_expected(s, hq, hspeed, projected)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
        np.testing.assert_array_equal(got, got.T)


def test_next_step_length_is_the_safeguarded_quadratic_minimiser(dll):
    """The stage layout's backtracking step (csqp.c and `condensed.next_step_length`): on a
    merit that is exactly quadratic in alpha the minimiser, where it lies within [0.1, 0.5] of
    the rejected step, else the nearer end; half the step where the merit is not finite or the
    quadratic has no minimum; the C and Python functions agree to 1 ulp-scale rounding."""
    from mjnmpc.control.backends.condensed import next_step_length

    fn = dll.mjnmpc_next_step_length
    fn.argtypes = [ctypes.c_double] * 4
    fn.restype = ctypes.c_double
    rng = np.random.default_rng(3)
    inside = 0
    for _ in range(2000):
        a_prev = 10.0 ** rng.uniform(-6, 0)
        merit, slope, c = (
            rng.normal() * 10,
            -(10.0 ** rng.uniform(-3, 3)),
            10.0 ** rng.uniform(-3, 5),
        )
        m_prev = merit + slope * a_prev + c * a_prev**2
        a = next_step_length(a_prev, m_prev, merit, slope)
        star = -slope / (2 * c)
        assert 0.1 * a_prev * (1 - 1e-12) <= a <= 0.5 * a_prev * (1 + 1e-12)
        if 0.1 * a_prev < star < 0.5 * a_prev:
            inside += 1
            assert a == pytest.approx(star, rel=1e-6)
        else:
            assert a == pytest.approx(0.1 * a_prev if star <= 0.1 * a_prev else 0.5 * a_prev)
        assert fn(a_prev, m_prev, merit, slope) == pytest.approx(a, rel=1e-12)
    assert inside > 50  # the draws reach the interior (128 of 2000), not only the clamps
    for bad in (np.nan, np.inf):
        assert next_step_length(0.5, bad, 1.0, -1.0) == 0.25 == fn(0.5, bad, 1.0, -1.0)
    # no minimum (the merit at a_prev below the tangent line): half the step
    assert next_step_length(1.0, -5.0, 0.0, -1.0) == 0.5 == fn(1.0, -5.0, 0.0, -1.0)


def test_positive_definite_test_is_the_small_layouts(dll):
    """The stage layout's positive definite test (csqp.c's qp_solve with pivot_rel 1e-12;
    `condensed.pd_relative` in Python) accepts a matrix iff every LDL
    pivot exceeds 1e-12 of its largest |H_kk|: positive definite matrices down to a smallest
    eigenvalue of 1e-9 of the largest pass (the Levenberg term keeps the condensed H there),
    indefinite ones down to -1e-6 of it and NaN fail, and the C and Python tests agree on
    every draw."""
    from mjnmpc.control.backends.condensed import pd_relative

    fn = dll.mjnmpc_pd_relative
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p]
    fn.restype = ctypes.c_int
    rng = np.random.default_rng(9)
    seen = {True: 0, False: 0}
    for trial in range(300):
        n = int(rng.integers(1, MAXN + 1))
        q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        kind = trial % 4
        lam = 10.0 ** rng.uniform(-2, 2, n)
        if kind == 1:
            lam[0] = -abs(lam[0]) * 1e-3  # slightly indefinite
        elif kind == 2:
            lam[0] = -1e-6 * lam.max()  # barely indefinite (an exactly singular matrix's
            # pivot is rounding, ~1e-16 x its condition: on either side of 1e-12)
        elif kind == 3:
            lam[0] = 1e-9 * lam.max()  # ill-conditioned but positive definite
        h = np.ascontiguousarray((q * lam) @ q.T)
        h = (h + h.T) / 2
        py, c = pd_relative(h), bool(fn(n, h.ctypes.data))
        assert py == c, (trial, kind, n, np.linalg.eigvalsh(h)[0] / lam.max())
        seen[py] += 1
        if kind == 0 or (kind == 3 and n > 1):
            assert py, (kind, n)
        if kind in (1, 2):
            assert not py
    assert seen[True] > 100 and seen[False] > 100
    bad = np.eye(3)
    bad[1, 1] = np.nan
    assert not pd_relative(bad) and not fn(3, np.ascontiguousarray(bad).ctypes.data)
