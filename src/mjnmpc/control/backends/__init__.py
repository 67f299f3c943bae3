"""NMPC solver backends, one module each, chosen by name (``controller.solver``):

* ``sqp``: `condensed.CondensedSqp`, the fast condensed SQP (compiled; its loop in C), its
  functions built by `condensed_build` and compiled by `condensed_codegen`;
* ``exact-sqp``: `exact_sqp.ExactSqpBackend`, an exact-Hessian SQP on the flat NLP;
* ``ipopt``: `ipopt.IpoptBackend`, CasADi + IPOPT on the flat NLP (the baseline);
* ``fatrop``: `fatrop.FatropBackend`, CasADi + fatrop on the multiple-shooting form of the same
  NLP (a second, structure-exploiting baseline: the benchmark's ``horizon`` section). Not a
  ``controller.solver`` choice (not in `SOLVERS`); ``NmpcProblem(..., solver="fatrop")`` builds it.

Each imports `mjnmpc.control.problem` and nothing of the controllers.
"""

from __future__ import annotations

from importlib import import_module

from mjnmpc.control.backends.base import Backend
from mjnmpc.control.config import SOLVERS
from mjnmpc.control.problem import NmpcNlp
from mjnmpc.errors import ConfigError

__all__ = ["make_backend", "BACKENDS", "BASELINES"]

BACKENDS = {
    "sqp": "mjnmpc.control.backends.condensed:CondensedSqp",
    "exact-sqp": "mjnmpc.control.backends.exact_sqp:ExactSqpBackend",
    "ipopt": "mjnmpc.control.backends.ipopt:IpoptBackend",
}
assert tuple(BACKENDS) == SOLVERS
BASELINES = {"fatrop": "mjnmpc.control.backends.fatrop:FatropBackend"}  # benchmark only


def make_backend(name: str, nlp: NmpcNlp) -> Backend:
    """The backend ``name`` built for ``nlp`` (imported only when asked for)."""
    known = {**BACKENDS, **BASELINES}
    if name not in known:
        raise ConfigError("controller.solver", name, f"one of {list(BACKENDS)}")
    module, _, cls = known[name].partition(":")
    backend = getattr(import_module(module), cls)
    if name == "sqp":
        cfg = nlp.config
        return backend(
            nlp,
            compile=cfg.codegen,
            max_iter=cfg.max_iter,
            tol=cfg.tol,
            rti=cfg.rti,
            final_step=cfg.final_step,
        )
    if name == "fatrop":
        return backend(nlp, tol=nlp.config.tol, max_iter=nlp.config.max_iter)
    return backend(nlp)
