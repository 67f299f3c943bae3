"""The step's sensitivities in vector lanes (mjnmpc.control.backends.lanes): the rewritten C
equals CasADi's own function (4 directions, and 7 with a padded lane), the solver built with
the lanes evaluates what CasADi's VM evaluates and reaches its optimum, and the rewrite refuses
code it does not know."""

import os
import platform
import subprocess

import casadi as ca
import numpy as np
import pytest

from mjnmpc.control.backends.condensed import CondensedSqp
from mjnmpc.control.backends.condensed_codegen import compile_library, compiler, lanes_enabled
from mjnmpc.control.backends.lanes import lane_body, lane_step_source
from mjnmpc.control.config import NmpcConfig
from mjnmpc.control.solver import NmpcProblem
from mjnmpc.model import ArmModel

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return " avx2" in f.read()
    except OSError:
        return False


def _is_gcc() -> bool:
    """The compiler is GCC (its preprocessor defines __GNUC__ and not __clang__)."""
    cc = compiler()
    if cc is None:
        return False
    p = subprocess.run([cc, "-dM", "-E", "-x", "c", os.devnull], capture_output=True, text=True)
    return "__GNUC__" in p.stdout and "__clang__" not in p.stdout


# the lanes run where GCC compiles for AVX2 (-march=native on such a CPU)
AVX2 = platform.machine() in ("x86_64", "AMD64") and _has_avx2() and _is_gcc()


def _fwd(step: ca.Function, nd: int, name: str) -> ca.Function:
    """The condensed build's ``fwd`` step (x, v, Sx, Su) -> (x+, S+) with nd directions."""
    nx, nq = step.size1_in(0), step.size1_in(1)
    x, v = ca.SX.sym("x", nx), ca.SX.sym("v", nq)
    sx, su = ca.SX.sym("Sx", nx, nd), ca.SX.sym("Su", nq, nd)
    xn = step(x, v)
    return ca.Function(
        name, [x, v, sx, su], [xn, ca.jtimes(xn, ca.vertcat(x, v), ca.vertcat(sx, su))]
    )


@pytest.fixture(scope="module")
def am():
    return ArmModel()


def test_lane_step_equals_casadi(am):
    """The paper's RK4 step (T = 0.5 s) with 4 and 7 directions (the 8th lane padded), in
    lanes, against CasADi's VM on random states, voltages and directions: x+ and S+ to 1e-13
    of their largest entry (the lanes differ from scalar code only in fused multiply-adds)."""
    step = am.step_fn("rk4", 0.5, 1)
    fns = [_fwd(step, nd, f"step_fwd_{nd}") for nd in (4, 7)]
    lanes = {f.name(): lane_step_source(step, f) for f in fns}
    assert all(code is not None for code in lanes.values())
    lib = compile_library(fns, 4, c_loop=False, lanes=lanes)
    assert lib is not None
    if AVX2:
        assert lanes_enabled(lib.path)
    rng = np.random.default_rng(3)
    for f in fns:
        ext = ca.external(f.name(), str(lib.path))
        for _ in range(5):
            args = [
                rng.uniform(-1.5, 1.5, 8),
                rng.uniform(-24, 24, 4),
                rng.normal(size=(8, f.size2_in(2))),
                rng.normal(size=(4, f.size2_in(2))),
            ]
            for ref, got in zip(f(*args), ext(*args)):
                ref, got = np.array(ref), np.array(got)
                assert np.abs(got - ref).max() <= 1e-13 * max(np.abs(ref).max(), 1.0)


def test_solver_with_lanes_matches_the_vm(am):
    """The paper's problem (2 obstacle slots) compiled with lanes: nmpc_eval (whose first step
    gets a structurally zero S_0) equals CasADi's VM to 1e-11 of each output's largest entry at
    random moves, and a solve from the same start reaches the VM solve's cost to 1e-9."""
    pb = NmpcProblem(am, NmpcConfig(), 2)
    lanes = pb.solver
    if not lanes.compiled:
        pytest.skip("the library did not compile")
    assert lanes.lanes_active == AVX2
    vm = CondensedSqp(lanes.build.nlp, compile=False)
    rng = np.random.default_rng(5)
    x0 = np.r_[am.inverse_kinematics(np.array([0.7, 0.1, 0.1])), np.zeros(4)]
    refs = np.tile([0.7, 0.1, 0.1], (5, 1))
    centres = np.tile([[0.6, 0.2, 0.0], [0.8, -0.1, 0.2]], (5, 1, 1))  # per prediction step
    p = pb.parameters(x0, refs, centres, [0.05, 0.08], 10.0, 0.8)
    for _ in range(4):
        u = rng.uniform(-20, 20, 4)
        for ref, got in zip(vm._call("eval", u, p), lanes._call("eval", u, p)):
            assert np.abs(got - ref).max() <= 1e-11 * max(np.abs(ref).max(), 1.0)
    r_vm, r_lanes = vm.solve(np.zeros(4), p), lanes.solve(np.zeros(4), p)
    assert r_vm.success and r_lanes.success
    assert abs(r_lanes.f - r_vm.f) <= 1e-9 * (1.0 + abs(r_vm.f))


def test_rewrite_refuses_unknown_code():
    """A step with a branch (fmax: CasADi generates a comparison) is left scalar: the rewrite
    returns None rather than guess; straight-line code it knows is rewritten."""
    x, v = ca.SX.sym("x", 2), ca.SX.sym("v", 1)
    branchy = ca.Function("branchy", [x, v], [x + ca.fmax(v, 0) * ca.vertcat(x[1], 1)])
    f = _fwd(branchy, 4, "branchy_fwd")
    assert lane_step_source(branchy, f) is None
    smooth = ca.Function("smooth", [x, v], [x + ca.sin(x[::-1]) * v])
    assert lane_step_source(smooth, _fwd(smooth, 4, "smooth_fwd")) is not None
    src = "/* g:(i0)->(o0) */\nstatic int casadi_f0(x) {\n  a0=frobnicate(a1);\n}\n"
    assert lane_body(src, "g", (0,)) is None


def test_large_sources_keep_the_scalar_code(am, monkeypatch):
    """A source above LARGE_SOURCE (compiled at -O1 without -march=native, so without AVX2)
    gets no lanes: its library is another one, and reports none."""
    from mjnmpc.control.backends import condensed_codegen

    step = am.step_fn("rk4", 0.5, 1)
    f = _fwd(step, 4, "step_fwd_large")
    lanes = {f.name(): lane_step_source(step, f)}
    small = compile_library([f], 4, c_loop=False, lanes=lanes)
    monkeypatch.setattr(condensed_codegen, "LARGE_SOURCE", 1000)  # [bytes]: every source
    large = compile_library([f], 4, c_loop=False, lanes=lanes)
    assert small is not None and large is not None and small.path != large.path
    assert lanes_enabled(small.path) == AVX2 and not lanes_enabled(large.path)
