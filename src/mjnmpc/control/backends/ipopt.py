"""The ``ipopt`` backend: CasADi + IPOPT on the flat SX NLP, exact Hessian (the baseline)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from mjnmpc.control.backends.base import FlatBackend, SqpResult
from mjnmpc.control.problem import NmpcNlp

__all__ = ["IpoptBackend"]


class IpoptBackend(FlatBackend):
    """CasADi's ``nlpsol("ipopt")`` with its default options but ``max_iter`` and ``tol``."""

    def _build(self, nlp: NmpcNlp) -> None:
        self._bounds = dict(lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": nlp.config.max_iter,
            "ipopt.tol": nlp.config.tol,
        }
        self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", self.nlp, opts)

    def solve(self, u0: np.ndarray, p: np.ndarray) -> SqpResult:
        res = self.solver(x0=u0, p=p, **self._bounds)
        stats = self.solver.stats()
        return SqpResult(
            np.asarray(res["x"]).ravel(),
            bool(stats.get("success", False)),
            int(stats.get("iter_count", 0)),
            str(stats.get("return_status", "")),
            float(res["f"]),
        )
