"""The text table of ``mjnmpc bench`` (without ``--json``): one block per section present."""

from __future__ import annotations

__all__ = ["format_table", "SOLVER_SECTIONS"]

SOLVER_SECTIONS = ("paper", "paper_fuzzy", "extended", "arm7")


def _solver_sections(b: dict) -> list[tuple[str, dict]]:
    """(label, section) of every solver section present, the real arms' one per arm."""
    out = [(k, b[k]) for k in SOLVER_SECTIONS if k in b]
    out += [(k, s) for k, s in b.get("real_arms", {}).items() if "skipped" not in s]
    return out


def _solver_rows(b: dict, sections: list[tuple[str, dict]]) -> list[str]:
    """The solver sections: closed-loop times, then the replay side by side with IPOPT."""
    rows = [
        f"{'[ms a sample]':<14} {'in the closed loop':^33} | {'replayed side by side, same instances':^63}".rstrip(),
        f"{'configuration':<14} {'ours median':>11} {'p95':>7} {'max':>7} {'iters':>5} |"
        f" {'ours median':>11} {'IPOPT median':>12} {'p95':>8} {'max':>8} {'speedup':>8} {'same opt':>9}",
    ]
    for key, s in sections:
        o, i, r = s["solve_ms"], s["ipopt_ms"], s["replay_ms"]
        rows.append(
            f"{key:<14} {o['median']:>11.3f} {o['p95']:>7.2f} {o['max']:>7.2f} "
            f"{s['iterations']['median']:>5.0f} | {r['median']:>11.3f} {i['median']:>12.2f} "
            f"{i['p95']:>8.2f} {i['max']:>8.2f} {s['speedup']:>7.0f}x "
            f"{100 * s['same_optimum']['share_within_1e-5']:>8.1f}%"
        )
    if "paper_fuzzy" in b:
        pf = b["paper_fuzzy"]["per_nlp_solve"]
        rows.append(
            f"{'  fuzzy, per NLP solve':<22} ours median {pf['ours_ms']['median']:.3f} ms, IPOPT "
            f"{pf['ipopt_ms']['median']:.2f} ms: {pf['speedup']:.0f}x ({pf['ours_ms']['n']} solves)"
        )
    rows.append(
        "  IPOPT's replayed median over our closed-loop median (caches cold after MuJoCo): "
        + ", ".join(f"{k} {s['speedup_vs_closed_loop_times']:.0f}x" for k, s in sections)
    )
    return rows


def _system_rows(b: dict) -> list[str]:
    """Closed-loop throughput, build times, render throughput and memory."""
    rows = []
    if "closed_loop" in b:
        cl = b["closed_loop"]
        share = ", ".join(f"{k} {100 * v:.0f} %" for k, v in cl["share"].items())
        rows.append(
            f"closed loop {cl['scenario']}: {cl['realtime_factor']:.0f}x real time, the median "
            f"of {len(cl.get('realtime_factor_runs', [0]))} runs "
            f"({cl['sim_time_s']:.0f} s in {cl['wall_time_s']:.3f} s; {share}); the first, "
            f"recording run: {cl.get('realtime_factor_first_run', float('nan')):.0f}x"
        )
    if "build_s" in b:
        bs = b["build_s"]
        rows.append(
            f"solver build: cold {bs['cold']:.2f} s, warm {bs['warm']:.2f} s (paper); "
            f"cold {bs['extended']['cold']:.2f} s, warm {bs['extended']['warm']:.2f} s (extended)"
        )
    if "render" in b:
        r = b["render"]
        rows.append(
            "render: "
            + (
                f"{r['fps']:.0f} frames/s at 640x480 ({r['backend']}, {r['note']})"
                if r.get("fps")
                else f"skipped ({r.get('skipped')})"
            )
        )
    rows.append(
        f"memory: peak RSS {b['memory']['peak_rss_mb']:.0f} MB (children "
        f"{b['memory']['peak_child_rss_mb']:.0f} MB)"
    )
    return rows


def _horizon_rows(horizon: dict) -> list[str]:
    """The horizon cells: ours, IPOPT and fatrop medians and the ratios."""
    rows = [
        "",
        f"{'horizon [ms]':<16} {'n':>4} {'loop':>6} {'ours':>9} {'IPOPT':>9} {'fatrop':>9}"
        f" {'vs IPOPT':>9} {'vs fatrop':>9} {'replayed':>9}",
    ]
    for key, c in horizon.items():
        rows.append(
            f"{key:<16} {c['n']:>4} {c['loop']:>6} {c['solve_ms']['median']:>9.3f} "
            f"{c['ipopt_ms']['median']:>9.1f} {c['fatrop_ms']['median']:>9.1f} "
            f"{c['speedup']:>8.0f}x {c['speedup_vs_fatrop']:>8.0f}x "
            f"{c['replayed']:>4}/{c['samples']}"
        )
    return rows


def _scale_rows(sc: dict) -> list[str]:
    """The scale rows: N spheres against build, solve, real time and memory."""
    rows = [
        "",
        f"scale: {sc['scenario']}, {sc['duration_s']:.0f} s",
        f"{'N':>5} {'slots':>5} {'build cold':>10} {'warm':>6} {'solve med':>9} {'max':>6} "
        f"{'real time':>9} {'RSS MB':>7} | vs N=2: {'solve':>5} {'build':>5} {'RT':>5}",
    ]
    for key, c in sc.items():
        if not key.startswith("N"):
            continue
        v = c["vs_N2"]
        rows.append(
            f"{key[1:]:>5} {c['slots']:>5} {c['build_s']['cold']:>9.2f}s "
            f"{c['build_s']['warm']:>5.2f}s {c['solve_ms']['median']:>8.3f}ms "
            f"{c['solve_ms']['max']:>5.2f} {c['realtime_factor']:>8.0f}x "
            f"{c['rss_mb']:>7.0f} |        {v['solve_median']:>5.2f} "
            f"{v['build_cold']:>5.2f} {v['realtime_factor']:>5.2f}"
        )
    return rows


def _peer_cases(b: dict) -> list[tuple[str, float, dict]]:
    """(label, our replayed median [ms], peer) for every section, cell and scene with a peer."""
    cases = [
        (k, s["replay_ms"]["median"], s["peer"]) for k, s in _solver_sections(b) if "peer" in s
    ]
    for key, c in b.get("horizon", {}).items():
        if "peer" in c:
            cases.append((f"horizon {key}", c["solve_ms"]["median"], c["peer"]))
    for key, c in b.get("scale", {}).items():
        if key.startswith("N") and "peer" in c:
            cases.append((f"scale {key}", c["peer"]["replay_ms"]["median"], c["peer"]))
    return cases


def _peer_variant(v: dict) -> str:
    """Median, the peer's median over ours, the share at our optimum; or ``skipped``."""
    if "skipped" in v:
        return f"{'skipped (*)':>27}"
    share = 100 * v["same_optimum"]["share_within_1e-6"]
    return f"{v['ms']['median']:>9.3f} {v['speedup']:>7.1f}x {share:>8.1f}%"


def _compile_s(v: dict) -> str:
    """The generated variant's gcc time (measured when compiled), each library once."""
    built = [x for x in v.get("build", []) if x.get("compile_s") is not None]
    libs = {x["library"]: x for x in built}
    if not libs:
        return f"{'-':>9}"
    cached = all(x.get("cache_hit") for x in built)  # no compile in this run
    return f"{sum(x['compile_s'] for x in libs.values()):>7.0f} s{' (cached)' if cached else ''}"


def _peer_rows(b: dict) -> list[str]:
    """The strongest peer (#27) beside ours in every case that has it, its options once."""
    cases = _peer_cases(b)
    if not cases:
        return []
    opts = b.get("peer", {}).get("options", {})
    rows = [
        "",
        "strongest peer: CasADi sqpmethod on IPOPT's NLP, "
        + ", ".join(f"{k}={v}" for k, v in opts.items()),
        f"{'[ms a sample]':<22} {'ours':>9} | {'called':>9} {'vs ours':>8} {'same opt':>9} |"
        f" {'generated':>9} {'vs ours':>8} {'same opt':>9} {'compile':>9}",
    ]
    reasons: dict[str, list[str]] = {}  # why the generated variant was skipped: the rows
    errors = []
    unconvexified = False  # a case ran the peer without its convexification (a legend then)
    for label, ours, peer in cases:
        pairs = [("", "called", "generated")]
        plain = peer.get("called_unconvexified")  # absent from benches before it
        if plain is not None and "skipped" not in plain:
            pairs.append((" (no cvx)", "called_unconvexified", "generated_unconvexified"))
            unconvexified = True
        for tag, called, generated in pairs:
            for v in (called, generated):
                if peer[v].get("error_share"):
                    errors.append(f"{label}{tag} {v} {100 * peer[v]['error_share']:.0f} %")
            gen = peer[generated]
            if "skipped" in gen:
                reasons.setdefault(gen["skipped"], []).append(label + tag)
            rows.append(
                f"{label + tag:<22} {ours:>9.3f} | {_peer_variant(peer[called])} |"
                f" {_peer_variant(gen)} {_compile_s(gen)}"
            )
    rows.append(
        "  vs ours: the peer's median over ours (ours faster by); same opt: share of the "
        "instances where the peer's cost is within 1e-6 (relative) of ours"
    )
    if unconvexified:
        rows.append(
            "  (no cvx): the same peer without its eigen-clip convexification, which fails on "
            "these Hessians (convexify_strategy=none, DAQP error_on_fail off)"
        )
    if errors:
        rows.append("  raised (the convexification or a QP failed; counted, at the warm start): ")
        rows[-1] += ", ".join(errors)
    rows += [f"  (*) {', '.join(labels)}: {r}" for r, labels in reasons.items()]
    return rows


def format_table(b: dict) -> str:
    """The benchmark ``b`` (`mjnmpc.studies.bench.suite.run_benchmark`'s dict) as text."""
    rows = [f"machine: {b['machine']}", ""]
    solver_keys = _solver_sections(b)
    if solver_keys:
        rows += _solver_rows(b, solver_keys)
    rows += [
        f"  real arm {k} skipped: {s['skipped']}"
        for k, s in b.get("real_arms", {}).items()
        if "skipped" in s
    ]
    rows.append("")
    rows += _system_rows(b)
    if solver_keys:
        rows.append(
            "same opt: share of the replayed instances where our optimum's cost is within 1e-5 "
            "(relative) of IPOPT's; the rest are other local optima of a non-convex NLP"
        )
    if "horizon" in b:
        rows += _horizon_rows(b["horizon"])
    if "scale" in b:
        rows += _scale_rows(b["scale"])
    rows += _peer_rows(b)
    return "\n".join(rows)
