"""The strongest peer measured (#27 item 1): CasADi's own ``sqpmethod`` with DAQP on the SAME
flat NLP the IPOPT baseline solves (`mjnmpc.control.problem.NmpcNlp.flat`: the Nc moves as the
variables, the dynamics inlined, Eq. 14 as the constraints), with `PEER_OPTIONS`, in two
variants:

- ``called``: ``nlpsol("sqpmethod")`` over the SX expressions, its loop in CasADi's VM;
- ``generated``: that whole solver (loop, DAQP and the expressions) generated to C with CasADi's
  ``CodeGenerator``, compiled with ``gcc`` `CFLAGS` against the DAQP shipped in CasADi's wheel
  (``casadi/include/daqp``, ``libdaqpstat.a``) into a shared library loaded with
  ``casadi.external``. The library is kept in the project's compile cache
  (`mjnmpc.cache.cache_dir`) under the hash of its source, the flags, CasADi's version and the
  CPU model -- the recipe of the condensed solver's library -- with its compile time beside it.

The peer's NLP holds as many obstacles as occupy a slot of the instances (the scene's own, up to
``obstacle_slots``; `PeerTally._peers`): our solver is compiled for its slots and skips the
empty ones at run time, a solver without slots solves the NLP of the scene's obstacles, so the
peer gets that -- its best case (the same cost function: an empty slot adds exactly 0).

The generated source grows with the NLP's Hessian (measured: the paper's Np = 5, Nc = 1 with
8 obstacle slots 9.3 MB, 134 s of gcc -O3 on this loaded 2-core machine; Np = Nc = 5 23 MB;
the 7-joint arm 63 MB; Np = Nc = 20 326 MB), so the generated variant is built only up to
`generated_max_mb` (``$MJNMPC_BENCH_PEER_MAX_MB``, default `GENERATED_MAX_MB`); beyond it the
variant says why it was skipped and the called one stands.

Where the arm has more joints or the control horizon more moves, that configuration fails
often, and not in the QP: its ``eigen-clip`` convexification stops with an error on Hessians
that are finite and positive definite (measured on `rs_panda`'s first iterates: eigenvalues
0.08 to 41, as numpy's ``eigh`` finds them), in CasADi 3.8.2's eigenvalue routine
(``casadi_cvx_symm_schur``; ``max_iter_eig = 5000`` instead of 200 still fails on a quarter of
`urdf_ur5`'s instances; ``eigen-reflect`` and ``regularize`` fail too). The called variant then
returns its iterate with success false, the generated one raises. So those sections also run the
same solver without the convexification (`UNCONVEXIFIED_OPTIONS`: ``convexify_strategy =
"none"``, DAQP's ``error_on_fail`` off, so a QP with an indefinite Hessian gives its best step
instead of ending the solve): the variants ``called_unconvexified`` and
``generated_unconvexified`` (`EXTRA_VARIANTS`), which reach our optimum on 99 % of both real
arms' instances (eigen-clip: 19 and 63 %) and 82 % at Np = Nc = 5 (62 %).

The generated function returns no statistics: its success is unknown (None) unless it raised
(``error_share``). Both variants are judged the same way against ours:
the cost of their moves under our predictor within 1e-6 (relative) of our cost ("same
optimum"), and their constraint violation within ``tol_pr``.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.cache import entry_lock
from mjnmpc.control.backends.condensed_codegen import CFLAGS as CONDENSED_CFLAGS
from mjnmpc.control.backends.condensed_codegen import compiler, install_library, run_compiler
from mjnmpc.control.problem import NmpcNlp, split_parameters
from mjnmpc.studies.bench.timing import stats

__all__ = [
    "ALL_VARIANTS",
    "EXTRA_VARIANTS",
    "PEER_OPTIONS",
    "UNCONVEXIFIED_OPTIONS",
    "VARIANTS",
    "CFLAGS",
    "GENERATED_MAX_MB",
    "PeerSqp",
    "PeerSolve",
    "PeerTally",
    "generated_max_mb",
    "peer_description",
]

# the configuration (#27): the fastest that reaches our optimum on most instances
PEER_OPTIONS: dict[str, Any] = {
    "qpsol": "daqp",
    "hessian_approximation": "exact",
    "convexify_strategy": "eigen-clip",
    "tol_pr": 1e-6,
    "tol_du": 1e-4,
    "max_iter": 50,
    "max_iter_ls": 10,
    "beta": 0.5,
    "min_step_size": 1e-10,
}
# the same solver without the convexification that fails on the larger Hessians (module doc)
UNCONVEXIFIED_OPTIONS: dict[str, Any] = {
    **PEER_OPTIONS,
    "convexify_strategy": "none",
    "qpsol_options": {"error_on_fail": False},
}
_QUIET = dict(print_header=False, print_iteration=False, print_status=False, print_time=False)
VARIANTS = ("called", "generated")  # the configuration, PEER_OPTIONS
EXTRA_VARIANTS = ("called_unconvexified", "generated_unconvexified")  # UNCONVEXIFIED_OPTIONS
ALL_VARIANTS = VARIANTS + EXTRA_VARIANTS
CFLAGS = CONDENSED_CFLAGS  # the issue's -O3 -march=native, and the rest of our solver's flags
_SHOWN = tuple(f for f in CFLAGS if f not in ("-shared", "-fPIC"))  # the optimisation flags
GENERATED_MAX_MB = 25.0  # [MB] of C: the paper shapes and Np = Nc = 5 (2-6 min of gcc each)
_BYTES_PER_INSTRUCTION = 30.0  # measured 31-41 B of C per Hessian instruction: a pre-check
_NAME = "mjnmpc_peer"
SAME_OPTIMUM = 1e-6  # relative cost gap to ours counted as the same optimum


def generated_max_mb() -> float:
    """The largest generated source compiled [MB]: ``$MJNMPC_BENCH_PEER_MAX_MB`` or the default."""
    raw = os.environ.get("MJNMPC_BENCH_PEER_MAX_MB")
    return float(raw) if raw else GENERATED_MAX_MB


def peer_description() -> dict:
    """The peer's settings, once for the benchmark's output."""
    return {
        "solver": "casadi.nlpsol('sqpmethod') on the flat NLP the IPOPT baseline solves",
        "options": {**PEER_OPTIONS, "print": "off"},
        "unconvexified_options": {**UNCONVEXIFIED_OPTIONS, "print": "off"},
        "variants": {
            "called": "nlpsol over the SX expressions (the loop in CasADi's VM)",
            "generated": "the whole solver generated to C, gcc " + " ".join(_SHOWN),
            "called_unconvexified": "called, with unconvexified_options (where eigen-clip fails)",
            "generated_unconvexified": "generated, with unconvexified_options",
        },
        "generated_max_mb": generated_max_mb(),
        "same_optimum": "cost of the peer's moves within 1e-6 (relative) of ours",
    }


@dataclass
class PeerSolve:
    """One solve of the peer: the moves ``x``, the constraint violation, the solver's success
    (None: the generated function reports none), iterations (None likewise), wall time [s]
    and whether it raised (``error``: CasADi's "Evaluation failed" -- the generated runtime
    returns an error where the eigen-clip convexification or, with DAQP's ``error_on_fail``,
    a QP fails -- or NaN; ``x`` is then the warm start)."""

    x: np.ndarray
    violation: float
    success: bool | None
    iterations: int | None
    solve_time: float
    error: bool = False


def _daqp_flags() -> list[str]:
    """Include path and library of the DAQP that CasADi's wheel ships."""
    import casadi as ca

    root = Path(ca.__file__).parent
    static = root / "libdaqpstat.a"
    lib = [str(static)] if static.is_file() else [f"-L{root}", "-ldaqp", f"-Wl,-rpath,{root}"]
    return [f"-I{root / 'include'}", *lib]


def _compile_cached(source: bytes, tmp: str, say: Callable[[str], None]) -> tuple[Path, dict]:
    """The library of ``source`` from the compile cache, compiled on a miss (atomic rename:
    another process may compile the same key)."""
    import casadi as ca

    from mjnmpc.cache import cache_dir, cpu_model

    version = str(getattr(ca, "__version__", ""))
    key = hashlib.sha256(
        source + " ".join(CFLAGS).encode() + version.encode() + cpu_model().encode()
    ).hexdigest()[:20]
    lib, meta = cache_dir() / f"peer_{key}.so", cache_dir() / f"peer_{key}.json"
    if not lib.is_file():
        with entry_lock(lib):  # one compile per key (the condensed solver's lock)
            if not lib.is_file():
                return lib, _compile_peer(source, tmp, lib, meta, say)
    info = json.loads(meta.read_text()) if meta.is_file() else {}
    return lib, {**info, "cache_hit": True}


def _compile_peer(
    source: bytes, tmp: str, lib: Path, meta: Path, say: Callable[[str], None]
) -> dict:
    """Compile the generated ``source`` (written in ``tmp``) into ``lib``, its compile time in
    ``meta``; `RuntimeError` without a compiler or if it fails."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (gcc, cc, clang or $CC)")
    say(f"  peer: gcc {' '.join(_SHOWN)} on {len(source) / 1e6:.1f} MB of generated C")
    src, out = Path(tmp, f"{_NAME}.c"), Path(tmp, "lib.so")
    t0 = time.perf_counter()
    p, flags = run_compiler(cc, CFLAGS, out, [src, *_daqp_flags()])
    if p.returncode != 0:
        raise RuntimeError(f"gcc failed: {(p.stderr.strip().splitlines() or ['?'])[0]}")
    info = {"compile_s": time.perf_counter() - t0, "compiler": cc, "flags": flags}
    meta.write_text(json.dumps(info))
    install_library(out, lib)
    return {**info, "cache_hit": False}


class PeerSqp:
    """CasADi's ``sqpmethod`` with `PEER_OPTIONS` on the flat NLP ``nlp`` (``{x, p, f, g}``)
    with the bounds of ``shape`` (an `NmpcNlp`), as ``variant`` (module doc).

    ``build`` holds what building it took [s] (and for ``generated`` the source size, the
    compile time -- measured when the library was compiled, kept beside it in the cache --
    and ``cache_hit``); ``skipped`` says why a generated variant was not built (then `solve`
    must not be called)."""

    def __init__(
        self,
        nlp: dict,
        shape: Any,
        variant: str,
        say: Callable[[str], None] = lambda msg: None,
    ) -> None:
        import casadi as ca

        if variant not in ALL_VARIANTS:
            raise ValueError(f"variant {variant!r}: one of {ALL_VARIANTS}")
        self.variant = variant
        opts = UNCONVEXIFIED_OPTIONS if variant in EXTRA_VARIANTS else PEER_OPTIONS
        self.lbx, self.ubx = np.asarray(shape.lbx, float), np.asarray(shape.ubx, float)
        self.lbg, self.ubg = np.asarray(shape.lbg, float), np.asarray(shape.ubg, float)
        self.skipped: str | None = None
        t0 = time.perf_counter()
        self.solver = ca.nlpsol(_NAME, "sqpmethod", nlp, {**opts, **_QUIET})
        self.build: dict[str, Any] = {"nlpsol_s": time.perf_counter() - t0}
        self._generated: Any = None
        if variant.startswith("generated"):
            self._generate(say)

    def _generate(self, say: Callable[[str], None]) -> None:
        """Generate the whole solver to C, compile it (or take it from the cache), load it."""
        import casadi as ca

        limit = generated_max_mb()
        n_hess = self.solver.get_function("nlp_hess_l").n_instructions()
        estimate = n_hess * _BYTES_PER_INSTRUCTION / 1e6
        if estimate > limit:  # not even generated: the source alone takes a minute at 300 MB
            self.skipped = (
                f"generated source ~{estimate:.0f} MB ({n_hess} Hessian instructions) above "
                f"the {limit:g} MB limit ($MJNMPC_BENCH_PEER_MAX_MB)"
            )
            return
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator(f"{_NAME}.c", {"with_header": False})
            cg.add(self.solver)
            cg.generate(tmp + os.sep)
            source = Path(tmp, f"{_NAME}.c").read_bytes()
            self.build.update(generate_s=time.perf_counter() - t0, source_mb=len(source) / 1e6)
            if len(source) / 1e6 > limit:
                self.skipped = (
                    f"generated source {len(source) / 1e6:.1f} MB above the {limit:g} MB "
                    "limit ($MJNMPC_BENCH_PEER_MAX_MB)"
                )
                return
            try:
                lib, info = _compile_cached(source, tmp, say)
            except RuntimeError as exc:
                self.skipped = str(exc)
                return
        self.build.update(info, library=str(lib))
        self._generated = ca.external(_NAME, str(lib))

    def _violation(self, x: np.ndarray, g: np.ndarray) -> float:
        """The largest violation of the bounds on ``x`` and on the constraints ``g``."""
        parts = [self.lbx - x, x - self.ubx, self.lbg - g, g - self.ubg, np.zeros(1)]
        return float(np.max(np.concatenate(parts)))

    def _stats(self) -> tuple[bool | None, int | None]:
        """Success and iterations of the last called solve; (None, None) where CasADi 3.8.2's
        ``stats()`` throws ("basic_string: construction from null": an exit without a status
        name; seen on every Np = Nc = 20 instance, whose solution is returned all the same)."""
        try:
            st = self.solver.stats()
        except RuntimeError:
            return None, None
        return bool(st.get("success", False)), int(st.get("iter_count", 0))

    def solve(self, u0: Any, p: np.ndarray) -> PeerSolve:
        """Solve from the moves ``u0`` (clipped to their bounds) with parameters ``p``."""
        x0 = np.clip(np.asarray(u0, dtype=float).ravel(), self.lbx, self.ubx)
        b = (self.lbx, self.ubx, self.lbg, self.ubg)
        t0 = time.perf_counter()
        try:
            if self._generated is not None:
                out = self._generated(x0, p, *b, 0, 0)
                x, g, success, iters = out[0], out[2], None, None
            else:
                r = self.solver(x0=x0, p=p, lbx=b[0], ubx=b[1], lbg=b[2], ubg=b[3])
                x, g = r["x"], r["g"]
        except RuntimeError:  # a failed QP in the generated runtime, NaN in evaluation
            failed = None if self._generated is not None else False
            return PeerSolve(x0, float("inf"), failed, 0, time.perf_counter() - t0, error=True)
        dt = time.perf_counter() - t0
        if self._generated is None:
            success, iters = self._stats()
        x = np.asarray(x, dtype=float).ravel()
        return PeerSolve(x, self._violation(x, np.asarray(g, float).ravel()), success, iters, dt)


def _share(flags: Sequence[bool]) -> float:
    return float(np.mean(flags)) if len(flags) else float("nan")


class PeerTally:
    """Both variants of the peer on replayed instances, against ours: per-sample and per-NLP
    times [ms], the relative gap of their cost (under our predictor) to ours where ours found a
    solution, their successes and constraint violations.

    Args:
        nlp_for: ``problem -> (flat NLP, NmpcNlp)``: the NLP the IPOPT baseline solves for a
            recorded problem; the peer solves it with as many obstacles as occupy a slot
            (`_peers`), one peer per problem shape and obstacle count.
        say: Progress messages (a compile takes minutes).
        variants: The variants run (default both).
        why_not: Why the others are not (said in the summary).
    """

    def __init__(
        self,
        nlp_for: Callable[[Any], tuple[dict, Any]],
        say: Callable[[str], None] = lambda msg: None,
        variants: Sequence[str] = VARIANTS,
        why_not: str = "",
    ) -> None:
        self._nlp_for, self.say = nlp_for, say
        self._nlps: dict[int, tuple[dict, Any]] = {}
        self.variants, self.why_not = tuple(variants), why_not
        self.peers: dict[tuple, dict[str, PeerSqp]] = {}
        self.shapes: dict[tuple, Any] = {}
        self.k: dict[int, int] = {}  # the peer's obstacle count per problem (by id)
        self.times: dict[str, list[float]] = {v: [] for v in ALL_VARIANTS}
        self.nlp_times: dict[str, list[float]] = {v: [] for v in ALL_VARIANTS}
        self.gaps: dict[str, list[float]] = {v: [] for v in ALL_VARIANTS}
        self.success: dict[str, list[bool]] = {v: [] for v in ALL_VARIANTS}
        self.violations: dict[str, list[float]] = {v: [] for v in ALL_VARIANTS}
        self.errors: dict[str, list[bool]] = {v: [] for v in ALL_VARIANTS}
        self.same_ms: dict[str, list[float]] = {v: [] for v in ALL_VARIANTS}  # at our optimum

    def _peers(self, pb: Any, p: np.ndarray, k: int) -> tuple[dict[str, PeerSqp], np.ndarray]:
        """The peer for ``pb``'s instance ``p`` on the NLP with ``k`` obstacles (the most that
        occupy a slot in the block: the scene's own obstacles, without our empty slots), and
        ``p`` in that NLP's layout, the instance's occupied slots first and empty ones after
        (`mjnmpc.control.slots`: a sphere 1 km away with radius -1, which adds exactly 0).
        Our solver is compiled for ``obstacle_slots`` and skips empty slots at run time (its
        stage variants); the peer gets the NLP a solver without slots would solve."""
        nlp, shape = self.nlp_for(pb)
        key = (pb.config, shape.n_obstacles, k)
        if key not in self.peers:
            own = shape  # every slot occupied: the recorded NLP itself
            if k != shape.n_obstacles:
                own = NmpcNlp(shape.model, shape.config, k)
                nlp = own.flat()[0]
            self.peers[key] = {v: PeerSqp(nlp, own, v, self.say) for v in self.variants}
            self.shapes[key] = own
        if k == shape.n_obstacles:
            return self.peers[key], p
        part = split_parameters(np.asarray(p, dtype=float), shape.sizes)
        Np, no = shape.config.Np, shape.n_obstacles
        order = np.argsort(~(part["obs_r"] > 0), kind="stable")[:k]  # occupied slots first
        centres = part["obs_c"].reshape(Np, no, 3)[:, order]
        radii = part["obs_r"][order]
        refs = part["ref"].reshape(Np, 3)
        p_k = self.shapes[key].parameters(
            part["x0"], refs, centres, radii, part["Q"], part["R"], part.get("floor")
        )
        return self.peers[key], p_k

    def _occupied(self, block: Sequence[list]) -> dict[int, int]:
        """The most occupied slots over the block's instances, per problem (by id)."""
        most: dict[int, int] = {}
        for solves in block:
            for pb, p, _, _ in solves:
                shape = self.nlp_for(pb)[1]
                n = int(shape.n_obstacles)
                if not n:
                    most[id(pb)] = 0
                    continue
                r = split_parameters(np.asarray(p, dtype=float), shape.sizes)["obs_r"]
                most[id(pb)] = max(most.get(id(pb), 0), int((r > 0).sum()))
        return most

    def block(self, block: Sequence[list], ours: Sequence[Sequence[tuple[bool, float]]]) -> None:
        """Each variant in turn on the samples of ``block`` (``[(problem, p, u_init, _), ...]``
        per sample), ``ours`` our (found, cost) for each of their solves."""
        for key, n in self._occupied(block).items():  # a block with more: a peer for more
            self.k[key] = max(self.k.get(key, 0), n)
        for v in self.variants:
            for solves, mine in zip(block, ours):
                t, skipped = 0.0, False
                for (pb, p, u0, _), (found, cost) in zip(solves, mine):
                    peers, p_peer = self._peers(pb, p, self.k[id(pb)])
                    peer = peers[v]
                    if peer.skipped:
                        skipped = True
                        break
                    r = peer.solve(u0, p_peer)
                    t += r.solve_time
                    self.nlp_times[v].append(1e3 * r.solve_time)
                    c = float(pb.predict(r.x.reshape(pb.config.Nc, -1), p)[2])
                    if found:
                        self.gaps[v].append((c - cost) / max(abs(cost), 1e-12))
                        if abs(self.gaps[v][-1]) <= SAME_OPTIMUM:
                            self.same_ms[v].append(1e3 * r.solve_time)
                    self.errors[v].append(r.error)
                    if r.success is not None:
                        self.success[v].append(r.success)
                    self.violations[v].append(r.violation)
                if not skipped:
                    self.times[v].append(1e3 * t)

    def nlp_for(self, pb: Any) -> tuple[dict, Any]:
        """``nlp_for(pb)``, once per problem (building a flat NLP takes a while)."""
        if id(pb) not in self._nlps:
            self._nlps[id(pb)] = self._nlp_for(pb)
        return self._nlps[id(pb)]

    def _variant(self, v: str, ours_median: float) -> dict:
        if v not in self.variants:
            why = self.why_not if v in VARIANTS else ""
            return {"skipped": why or "not run in this section", "build": []}
        builds = [peers[v].build for peers in self.peers.values()]
        skipped = [peers[v].skipped for peers in self.peers.values() if peers[v].skipped]
        if skipped or not self.times[v]:
            return {"skipped": skipped[0] if skipped else "no instances", "build": builds}
        g = np.abs(self.gaps[v])
        nan = float("nan")
        return {
            "ms": stats(self.times[v]),
            "per_nlp_ms": stats(self.nlp_times[v]),
            "speedup": float(np.median(self.times[v])) / ours_median,
            "same_optimum": {
                "instances": int(g.size),
                "share_within_1e-6": float(np.mean(g <= SAME_OPTIMUM)) if g.size else nan,
                "share_within_1e-5": float(np.mean(g <= 1e-5)) if g.size else nan,  # as IPOPT's
                "share_peer_lower": float(np.mean(np.asarray(self.gaps[v]) < -SAME_OPTIMUM))
                if g.size
                else nan,
                "median_abs_rel_cost_gap": float(np.median(g)) if g.size else nan,
            },
            # per NLP, the solves that reached our optimum only (a failed solve may be quick)
            "per_nlp_ms_at_same_optimum": stats(self.same_ms[v]) if self.same_ms[v] else None,
            "success_share": _share(self.success[v]) if self.success[v] else None,
            "error_share": _share(self.errors[v]),
            "feasible_share": _share([x <= PEER_OPTIONS["tol_pr"] for x in self.violations[v]]),
            "build": builds,
        }

    def summary(self, ours_ms: Sequence[float]) -> dict:
        """``{variant: {"ms", "per_nlp_ms", "speedup" (the peer's median over ours: how many
        times ours is faster), "same_optimum", "per_nlp_ms_at_same_optimum", "success_share"
        (None for the generated variant), "error_share", "feasible_share", "build"}}``, or
        ``{"skipped", "build"}`` for a variant not built."""
        med = float(np.median(ours_ms))
        return {v: self._variant(v, med) for v in ALL_VARIANTS}
