"""The paired comparison of a sweep's settings (``mjnmpc sweep-summary``) from its
``results.csv``, and its figure."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from mjnmpc.errors import ConfigError, unknown_key

__all__ = ["plot_summary", "summarize"]

REQUIRED_COLUMNS = (
    "id",
    "draw",
    "setting",
    "status",
    "rms_tracking_error_m",
    "rms_tracking_error_away_m",
    "collisions",
    "min_clearance_m",
)


def _read_table(out: Path) -> list[dict]:
    """The rows of ``OUT/results.csv``, checked: a CSV that ``mjnmpc sweep`` did not write (other
    columns, a draw that is no integer) is one line, not a traceback."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        raise ConfigError("SWEEP_DIR", str(out), "a sweep output directory with results.csv")
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            cols = reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError("SWEEP_DIR", str(path), f"a readable results.csv ({exc})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        raise ConfigError(
            "SWEEP_DIR",
            str(path),
            f"a results.csv written by mjnmpc sweep (no column {missing[0]!r})",
        )
    for i, r in enumerate(rows):
        d = r.get("draw")
        if not isinstance(d, str) or not d.strip().isdigit() or None in r:
            raise ConfigError(
                "SWEEP_DIR",
                str(path),
                f"a results.csv written by mjnmpc sweep "
                f"(row {i + 2}: draw {d!r} is not an integer)",
            )
    return rows


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def summarize(out: str | Path, baseline: str | None = None) -> tuple[str, dict]:
    """The paired comparison of a sweep's settings: a text table and its numbers."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (e.g. never away)
        return _summarize(out, baseline)


def _summarize(out, baseline):
    rows = _read_table(Path(out))
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    by = {s: {int(r["draw"]): r for r in rows if r["setting"] == s} for s in settings}
    valid = [
        d
        for d in sorted({int(r["draw"]) for r in rows})
        if all(d in by[s] and by[s][d]["status"] in ("completed", "failed") for s in settings)
    ]
    stats = {}
    lines = [
        f"{len(rows)} runs, {len(valid)} draws valid for every setting "
        f"({len({int(r['draw']) for r in rows}) - len(valid)} invalid: e.g. the start penetrates "
        "the obstacle)",
        "",
        f"{'setting':<14} {'RMS median':>10} {'IQR':>15} {'RMS away':>9} {'collide':>8} "
        f"{'clear med':>9} {'clear min':>9} {'at t':>6}   [mm, s; collide = runs with any contact; "
        "at t: when the worst run's minimum occurs]",
    ]
    for s in settings:
        rms = np.array([_f(by[s][d]["rms_tracking_error_m"]) for d in valid]) * 1e3
        away = np.array([_f(by[s][d]["rms_tracking_error_away_m"]) for d in valid]) * 1e3
        col = np.array([_f(by[s][d]["collisions"]) for d in valid])
        clr = np.array([_f(by[s][d]["min_clearance_m"]) for d in valid]) * 1e3
        clr_t = np.array([_f(by[s][d].get("min_clearance_time_s")) for d in valid])
        worst = int(np.nanargmin(clr)) if np.isfinite(clr).any() else None
        q1, q3 = np.nanpercentile(rms, [25, 75]) if len(rms) else (math.nan, math.nan)
        stats[s] = {
            "rms_median_mm": float(np.nanmedian(rms)) if len(rms) else math.nan,
            "rms_iqr_mm": [float(q1), float(q3)],
            "rms_away_median_mm": float(np.nanmedian(away)) if len(away) else math.nan,
            "runs_with_collision": int(np.sum(col > 0)),
            "clearance_median_mm": float(np.nanmedian(clr)) if len(clr) else math.nan,
            "clearance_min_mm": float(np.nanmin(clr)) if len(clr) else math.nan,
            "clearance_min_time_s": float(clr_t[worst]) if worst is not None else math.nan,
            "clearance_time_median_s": float(np.nanmedian(clr_t))
            if np.isfinite(clr_t).any()
            else math.nan,
            "n": len(valid),
        }
        st = stats[s]
        lines.append(
            f"{s:<14} {st['rms_median_mm']:>10.1f} {f'[{q1:.1f}, {q3:.1f}]':>15} "
            f"{st['rms_away_median_mm']:>9.1f} {st['runs_with_collision']:>4d}/{len(valid):<3d} "
            f"{st['clearance_median_mm']:>9.1f} {st['clearance_min_mm']:>9.1f} "
            f"{st['clearance_min_time_s']:>6.1f}"
        )
    if baseline is not None and baseline not in settings:
        raise unknown_key("--baseline", baseline, settings)
    base = baseline or next((s for s in settings if "fuzzy" in s.lower()), settings[0])
    lines.append("")
    for s in settings:
        if s == base:
            continue
        a = np.array([_f(by[base][d]["rms_tracking_error_m"]) for d in valid])
        b = np.array([_f(by[s][d]["rms_tracking_error_m"]) for d in valid])
        ca = np.array([_f(by[base][d]["collisions"]) > 0 for d in valid], dtype=bool)
        cb = np.array([_f(by[s][d]["collisions"]) > 0 for d in valid], dtype=bool)
        better = float(np.mean(a < b)) if len(a) else math.nan
        both_clear = ~ca & ~cb
        better_clear = (
            float(np.mean(a[both_clear] < b[both_clear])) if both_clear.any() else math.nan
        )
        stats[f"{base} vs {s}"] = {
            "share_lower_rms": better,
            "share_lower_rms_both_collision_free": better_clear,
            "median_rms_difference_mm": float(np.nanmedian(a - b) * 1e3) if len(a) else math.nan,
        }
        lines.append(
            f"paired, {base} vs {s}: lower RMS in {100 * better:.0f} % of draws "
            f"({100 * better_clear:.0f} % of those where neither collides), "
            f"median difference {stats[f'{base} vs {s}']['median_rms_difference_mm']:+.1f} mm"
        )
    return "\n".join(lines), stats


def plot_summary(out: str | Path) -> Path:
    """``OUT/summary.png``: RMS error and minimum clearance per setting over the valid draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _read_table(Path(out))
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    ok = [r for r in rows if r["status"] in ("completed", "failed")]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))

    def finite(values):  # a box of no values (an all-invalid setting) is drawn empty
        v = np.array(values, dtype=float)
        return v[np.isfinite(v)]

    data = [
        finite([_f(r["rms_tracking_error_m"]) * 1e3 for r in ok if r["setting"] == s])
        for s in settings
    ]
    ax[0].boxplot(data)
    ax[0].set_xticks(range(1, len(settings) + 1), settings)
    ax[0].set_ylabel("RMS tracking error [mm]")
    if any(len(d) and np.all(d > 0) for d in data):  # a log scale needs positive values
        ax[0].set_yscale("log")
    clr = [
        finite([_f(r["min_clearance_m"]) * 1e3 for r in ok if r["setting"] == s]) for s in settings
    ]
    ax[1].boxplot(clr)
    ax[1].set_xticks(range(1, len(settings) + 1), settings)
    ax[1].axhline(0, color="r", lw=0.8)
    ax[1].set_ylabel("minimum clearance [mm] (< 0: contact)")
    try:
        name = json.loads((Path(out) / "sweep.json").read_text())["name"]
    except (OSError, ValueError, KeyError):
        name = Path(out).name
    fig.suptitle(f"{name}: {len(ok)} runs that started collision-free")
    fig.tight_layout()
    path = Path(out) / "summary.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
