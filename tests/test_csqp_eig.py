"""The stage blocks' PSD projection in csqp.c (Householder tridiagonalisation and implicit QL,
`eig_sym`; Jacobi where QL does not converge) against numpy's eigh, on the matrices it meets
and on the hard cases of an eigen-solver: rank-deficient (a redundant arm's stage Hessian),
indefinite, repeated eigenvalues, diagonal, zero, 1 x 1, and the largest block size."""

import ctypes
import subprocess

import numpy as np
import pytest

from mjnmpc.control.backends.condensed_codegen import CSQP_SOURCE, compiler

STUBS = """
typedef long long int casadi_int;
int nmpc_eval(const double** a, double** r, casadi_int* iw, double* w, int m) { return 0; }
int nmpc_eval_work(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return 0; }
int nmpc_fg(const double** a, double** r, casadi_int* iw, double* w, int m) { return 0; }
int nmpc_fg_work(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return 0; }
"""
MAXN = 16


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """mjnmpc_project_psd_stage of csqp.c compiled alone (stubs for the generated functions)."""
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler")
    tmp = tmp_path_factory.mktemp("csqp")
    (tmp / "stubs.c").write_text(STUBS)
    lib = tmp / "csqp.so"
    cmd = [cc, "-O2", "-shared", "-fPIC", f"-DMJNMPC_MAXN={MAXN}", str(CSQP_SOURCE)]
    subprocess.run([*cmd, str(tmp / "stubs.c"), "-o", str(lib), "-lm"], check=True)
    fn = ctypes.CDLL(str(lib)).mjnmpc_project_psd_stage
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
