"""Tables and figures of #17 from sweep results (``OUT/runs/*.json`` of ``mjnmpc sweep``).

The sweeps list their placements as a grid (scripts/make_placements.py), so runs are paired by
placement (the ``param:obstacles.0.centre`` column), not by draw as ``mjnmpc sweep-summary`` does.
A placement counts only if it ran (completed or failed) for every setting compared.

    # the map of the paper's claim: a table and docs/claim-map.png
    python scripts/claim_map.py map runs/sweeps/claim-map [--plot docs/claim-map.png]
    # the predictive tuner: choose on the training sweep, judge on the held-out one
    python scripts/claim_map.py tuner runs/sweeps/tuner-train runs/sweeps/tuner-heldout \
        [--plot docs/tuner-heldout.png]

Both print Markdown and write ``summary-17.json`` into each sweep folder.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

PAPER = "paper"  # the condition label of the paper's point in claim-map.toml


def read(out: str | Path) -> dict[str, dict[str, dict]]:
    """setting -> placement -> metrics, from the per-run files ``OUT/runs/*.json`` (so a sweep
    stopped early counts the placements it finished for every setting)."""
    by: dict[str, dict[str, dict]] = {}
    # in the spec's order of settings (the run id ends in -s<index>)
    for f in sorted(
        (Path(out) / "runs").glob("*.json"), key=lambda f: (int(f.stem.rsplit("-s", 1)[1]), f.stem)
    ):
        rec = json.loads(f.read_text())
        m = dict(rec.get("metrics") or {})
        m.setdefault("status", "error" if rec.get("error") else "")
        by.setdefault(rec["setting"], {})[json.dumps(rec["params"].get("obstacles.0.centre"))] = m
    return by


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def paired(by, settings) -> list[str]:
    """Placements that ran for every one of ``settings``."""
    keys = set.intersection(*(set(by[s]) for s in settings))
    return sorted(
        k for k in keys if all(by[s][k]["status"] in ("completed", "failed") for s in settings)
    )


def col(by, s, keys, name, scale=1.0) -> np.ndarray:
    return np.array([_f(by[s][k][name]) for k in keys]) * scale


def stats(by, s, keys) -> dict:
    rms = col(by, s, keys, "rms_tracking_error_m", 1e3)
    clr = col(by, s, keys, "min_clearance_m", 1e3)
    t = col(by, s, keys, "min_clearance_time_s")
    w = int(np.nanargmin(clr))
    return {
        "n": len(keys),
        "rms_median_mm": float(np.median(rms)),
        "rms_iqr_mm": [float(x) for x in np.percentile(rms, [25, 75])],
        "rms_away_median_mm": float(
            np.nanmedian(col(by, s, keys, "rms_tracking_error_away_m", 1e3))
        ),
        "rms_near_median_mm": float(
            np.nanmedian(col(by, s, keys, "rms_tracking_error_near_m", 1e3))
        ),
        "contact_runs": int(np.sum(col(by, s, keys, "collisions") > 0)),
        "clearance_median_mm": float(np.median(clr)),
        "clearance_worst_mm": float(clr[w]),
        "clearance_worst_time_s": float(t[w]),
        "failed_runs": int(sum(by[s][k]["status"] == "failed" for k in keys)),
    }


def versus(by, a, b, keys) -> dict:
    """Paired: a against b (RMS difference a - b; 'beats' = strictly lower RMS)."""
    ra, rb = (
        col(by, a, keys, "rms_tracking_error_m", 1e3),
        col(by, b, keys, "rms_tracking_error_m", 1e3),
    )
    return {
        "median_diff_mm": float(np.median(ra - rb)),
        "share_beats": float(np.mean(ra < rb)),
        "share_ties": float(np.mean(ra == rb)),
        "n": len(keys),
    }


# -- the map ---------------------------------------------------------------------------------------
def claim_map(out, plot=None) -> dict:
    by = read(out)
    conds = list(dict.fromkeys(s.split(" | ")[0] for s in by))
    result = {}
    lines = [
        "| condition | n | fuzzy RMS median | best fixed | its RMS median | paired median difference (fuzzy − fixed) | fuzzy lower in | contact runs: fuzzy / fixed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in conds:
        fz = f"{c} | fuzzy"
        fixed = [s for s in by if s.startswith(c + " | ") and s != fz]
        own = bool(fixed)
        if not own:  # a tuner-only condition (the boundary): the paper point's fixed weights
            fixed = [s for s in by if s.startswith(PAPER + " | ") and s != f"{PAPER} | fuzzy"]
        keys = paired(by, [fz] + fixed)
        st = {s: stats(by, s, keys) for s in [fz] + fixed}
        # the best fixed weight of the cell: the lowest median RMS among those with the fewest
        # contact runs no larger than the fuzzy tuner's, else the lowest median RMS
        safe = [s for s in fixed if st[s]["contact_runs"] <= st[fz]["contact_runs"]]
        best = min(safe or fixed, key=lambda s: st[s]["rms_median_mm"])
        v = versus(by, fz, best, keys)
        result[c] = {
            "settings": st,
            "best_fixed": best,
            "fuzzy_vs_best": v,
            "fixed_from_paper_point": not own,
        }
        lines.append(
            f"| {c} | {len(keys)} | {st[fz]['rms_median_mm']:.1f} mm | {best.split(' | ')[1]}"
            f"{'' if own else ' (paper point)'} | {st[best]['rms_median_mm']:.1f} mm | "
            f"{v['median_diff_mm']:+.1f} mm | {100 * v['share_beats']:.0f} % | "
            f"{st[fz]['contact_runs']} / {st[best]['contact_runs']} |"
        )
    print("\n".join(lines))
    (Path(out) / "summary-17.json").write_text(json.dumps(result, indent=1))
    if plot:
        _plot_map(result, plot)
    return result


def _plot_map(result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = list(result)
    diff = [result[c]["fuzzy_vs_best"]["median_diff_mm"] for c in conds]
    n = [result[c]["fuzzy_vs_best"]["n"] for c in conds]
    fz = [100 * result[c]["settings"][f"{c} | fuzzy"]["contact_runs"] / m for c, m in zip(conds, n)]
    fx = [
        100 * result[c]["settings"][result[c]["best_fixed"]]["contact_runs"] / m
        for c, m in zip(conds, n)
    ]
    fig, ax = plt.subplots(1, 2, figsize=(11, 0.45 * len(conds) + 1.6), sharey=True)
    y = np.arange(len(conds))
    ax[0].barh(y, diff, color=["tab:green" if d < 0 else "tab:red" for d in diff])
    ax[0].axvline(0, color="k", lw=0.8)
    ax[0].set_xscale("symlog", linthresh=1.0)  # -0.3 mm and +196 mm on one axis
    for yi, d in zip(y, diff):
        ax[0].annotate(
            f"{d:+.1f}",
            (d, yi),
            xytext=(4 if d >= 0 else -4, 0),
            textcoords="offset points",
            ha="left" if d >= 0 else "right",
            va="center",
            fontsize=8,
        )
    ax[0].set_yticks(y, conds)
    ax[0].invert_yaxis()
    ax[0].set_xlabel(
        "median paired RMS difference, fuzzy − best fixed [mm, symlog]\n(< 0: the paper's tuner tracks better)"
    )
    ax[1].barh(y - 0.2, fz, height=0.4, label="fuzzy (Table V)", color="tab:orange")
    ax[1].barh(y + 0.2, fx, height=0.4, label="best fixed R", color="tab:blue")
    ax[1].set_xlabel("runs with a contact [%]")
    ax[1].legend(loc="lower right")
    for a in ax:
        a.grid(axis="x", alpha=0.3)
    span = f"{min(n)}" if min(n) == max(n) else f"{min(n)}–{max(n)}"
    fig.suptitle(
        f"Where the paper's fuzzy tuner pays off: {span} placements per cell, paired (claim-map)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"\nwrote {path}", file=sys.stderr)


# -- the tuner -------------------------------------------------------------------------------------
def is_fixed(s: str) -> bool:
    return s.startswith("R=")


def tuner(train, heldout, plot=None) -> dict:
    tr, ho = read(train), read(heldout)
    keys = paired(tr, list(tr))
    st = {s: stats(tr, s, keys) for s in tr}
    fixed = [s for s in tr if is_fixed(s)]
    cands = [s for s in tr if s.startswith("tuner")]
    clean = [s for s in fixed if st[s]["contact_runs"] == 0]
    best_fixed = min(clean or fixed, key=lambda s: st[s]["rms_median_mm"])
    ok = [s for s in cands if st[s]["contact_runs"] == 0] or cands
    best_tuner = min(ok, key=lambda s: st[s]["rms_median_mm"])
    out = {
        "train": {
            "n": len(keys),
            "settings": st,
            "best_fixed": best_fixed,
            "best_tuner": best_tuner,
            "tuner_vs_best_fixed": versus(tr, best_tuner, best_fixed, keys),
        }
    }
    hkeys = paired(ho, list(ho))
    hst = {s: stats(ho, s, hkeys) for s in ho}
    t = "tuner"
    v = versus(ho, t, best_fixed, hkeys)
    accept = {
        "contact_runs_0": hst[t]["contact_runs"] == 0,
        "median_not_larger": hst[t]["rms_median_mm"] <= hst[best_fixed]["rms_median_mm"],
        "beats_in_half": v["share_beats"] >= 0.5,
        "n_at_least_100": len(hkeys) >= 100,
    }
    out["heldout"] = {
        "n": len(hkeys),
        "settings": hst,
        "tuner_vs_best_fixed": v,
        "vs": {s: versus(ho, t, s, hkeys) for s in ho if s != t},
        "acceptance": accept,
        "met": all(accept.values()),
    }
    for name, d, _table in (
        ("training (seed 2)", out["train"], tr),
        ("held-out (seed 3)", out["heldout"], ho),
    ):
        print(f"\n{name}: {d['n']} placements\n")
        print(
            "| setting | RMS median | IQR | RMS away | RMS near | contact runs | min clearance median | worst | at t |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for s, x in d["settings"].items():
            print(
                f"| {s} | {x['rms_median_mm']:.1f} mm | {x['rms_iqr_mm'][0]:.1f} – {x['rms_iqr_mm'][1]:.1f} | "
                f"{x['rms_away_median_mm']:.1f} | {x['rms_near_median_mm']:.1f} | {x['contact_runs']} / {x['n']} | "
                f"{x['clearance_median_mm']:.1f} mm | {x['clearance_worst_mm']:.1f} mm | {x['clearance_worst_time_s']:.1f} s |"
            )
    print(f"\nchosen on training: best fixed = {best_fixed}, tuner = {best_tuner}")
    for s, x in out["heldout"]["vs"].items():
        print(
            f"held-out, tuner vs {s}: lower RMS in {100 * x['share_beats']:.0f} % "
            f"(ties {100 * x['share_ties']:.0f} %), median difference {x['median_diff_mm']:+.1f} mm"
        )
    print(f"acceptance: {accept} -> {'met' if out['heldout']['met'] else 'NOT met'}")
    (Path(heldout) / "summary-17.json").write_text(json.dumps(out, indent=1))
    if plot:
        _plot_frontier(out, plot)
    return out


def _plot_frontier(out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for part, mk in (("train", "o"), ("heldout", "s")):
        for s, x in out[part]["settings"].items():
            c = (
                "tab:green"
                if s.startswith("tuner")
                else "tab:orange"
                if "fuzzy" in s
                else "tab:blue"
            )
            ax.scatter(
                x["contact_runs"],
                x["rms_median_mm"],
                marker=mk,
                color=c,
                facecolors="none" if part == "train" else c,
            )
            ax.annotate(
                f"{s} ({'train' if part == 'train' else 'held-out'})",
                (x["contact_runs"], x["rms_median_mm"]),
                fontsize=7,
                xytext=(6, 9 if part == "train" else -9),
                textcoords="offset points",
            )
    ax.set_xlabel("runs with a contact (of ~100)")
    ax.set_ylabel("median RMS tracking error [mm]")
    ax.set_yscale("log")
    ax.set_title("RMS vs contacts: training (open) and held-out (filled) placements")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}", file=sys.stderr)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    m = sub.add_parser("map")
    m.add_argument("out")
    m.add_argument("--plot")
    t = sub.add_parser("tuner")
    t.add_argument("train")
    t.add_argument("heldout")
    t.add_argument("--plot")
    a = ap.parse_args(argv)
    if a.what == "map":
        claim_map(a.out, a.plot)
    else:
        tuner(a.train, a.heldout, a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
