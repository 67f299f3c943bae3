"""`condensed_codegen.inline_min_max`: CasADi's casadi_fmax / casadi_fmin with libm's calls
replaced by inline expressions give the same values as libm on the values where fmax and fmin
are subtle (NaNs, signed zeros, infinities, subnormals), and the rewrite finds what CasADi
generates (a CasADi whose code it no longer matches fails here, not silently). Of -0 and +0
either may come: C99 leaves it unspecified, and gcc, which takes fmax as commutative, may swap
the arguments of libm's call (measured: fmax(+0, -0) gives +0 or -0 with the same glibc)."""

from __future__ import annotations

import itertools
import subprocess

import casadi as ca
import numpy as np
import pytest

from mjnmpc.control.backends.condensed_codegen import (
    CFLAGS,
    LIBM_MIN_MAX,
    compiler,
    inline_min_max,
)

SPECIAL = [0.0, -0.0, 1.0, -1.0, 3.5, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 1e-310, 1e308]


def _source() -> str:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("mm", [x, y], [ca.fmax(x, y), ca.fmin(x, y), ca.fmin(ca.fmax(x, 0), 1)])
    cg = ca.CodeGenerator("mm.c", {"with_header": False})
    cg.add(f)
    return cg.dump()


def test_the_rewrite_finds_casadis_calls():
    src = _source()
    for call in LIBM_MIN_MAX:
        assert call in src  # what CasADi 3.8's codegen emits
    out = inline_min_max(src)
    assert not any(call in out for call in LIBM_MIN_MAX)
    assert "fmax(x, y)" not in out and "fmin(x, y)" not in out
    assert inline_min_max("int f(void) { return 0; }") == "int f(void) { return 0; }"


def _build(tmp_path, name: str, src: str):
    cc = compiler()
    c, lib = tmp_path / f"{name}.c", tmp_path / f"{name}.so"
    c.write_text(src)
    p = subprocess.run([cc, *CFLAGS, "-o", str(lib), str(c), "-lm"], capture_output=True)
    assert p.returncode == 0, p.stderr
    return ca.external("mm", str(lib))


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_inline_min_max_equals_libm(tmp_path):
    src = _source()
    libm, inline = _build(tmp_path, "libm", src), _build(tmp_path, "inline", inline_min_max(src))
    pairs = list(itertools.product(SPECIAL, SPECIAL))
    for x, y in pairs:
        a = np.array([float(v) for v in libm(x, y)])
        b = np.array([float(v) for v in inline(x, y)])
        # the same values: NaN where libm gives NaN (a NaN argument yields the other one)
        assert np.array_equal(np.isnan(a), np.isnan(b)), (x, y, a, b)
        ok = ~np.isnan(a)
        assert np.array_equal(a[ok], b[ok]), (x, y, a, b)  # (-0 == +0)
        if not (np.isnan(x) and np.isnan(y)):
            assert not np.isnan(b[:2]).any(), (x, y, b)
