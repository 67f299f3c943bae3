"""The paired comparison of a sweep's settings (``mjnmpc sweep-summary``) from its
``results.csv``, and its figure.

The unit of the statistics is a draw at a grid point (``d0007-g01``): every run of a sweep is
one unit under one setting. A unit counts when every setting's run of it completed or failed
(an invalid draw -- a start inside the obstacle -- is left out for all settings alike), and
the comparisons pair the same unit across settings. With more than one grid point the same
table follows for each grid point on its own."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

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
NUMBER_COLUMNS = (  # a cell of these is a number (nan included) or empty (a run without it)
    "rms_tracking_error_m",
    "max_tracking_error_m",
    "rms_tracking_error_away_m",
    "rms_tracking_error_near_m",
    "min_clearance_m",
    "min_clearance_time_s",
    "collisions",
)
RESULTS = ("completed", "failed")  # the statuses a run has metrics with
Unit = tuple[int, int]  # (draw, grid point)


def _read_table(out: Path) -> list[dict]:
    """The rows of ``OUT/results.csv``, checked: a CSV that ``mjnmpc sweep`` did not write (other
    columns, a draw that is no integer, a metric that is no number) or one with no run is one
    line, not a traceback."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        raise ConfigError("SWEEP_DIR", str(out), "a sweep output directory with results.csv")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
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
    if not rows:
        raise ConfigError(
            "SWEEP_DIR", str(path), "a results.csv with at least one run (it has only its header)"
        )
    for i, r in enumerate(rows):
        _check_row(r, i + 2, path)
    return rows


def _check_row(r: dict, line: int, path: Path) -> None:
    def bad(what: str) -> ConfigError:
        return ConfigError(
            "SWEEP_DIR", str(path), f"a results.csv written by mjnmpc sweep (row {line}: {what})"
        )

    d = r.get("draw")
    if not isinstance(d, str) or not d.strip().isdigit() or None in r:
        raise bad(f"draw {d!r} is not an integer")
    g = r.get("grid")
    if g not in (None, "") and not str(g).strip().isdigit():
        raise bad(f"grid {g!r} is not an integer")
    for col in NUMBER_COLUMNS:
        cell = r.get(col)
        if cell not in (None, "") and _number(cell) is None:
            raise bad(f"{col} {cell!r} is not a number")


def _number(cell: Any) -> float | None:
    try:
        return float(cell)
    except (TypeError, ValueError):
        return None


def _f(x: Any) -> float:
    """A checked cell as a number; an empty one (a run without that metric) is NaN."""
    v = _number(x)
    return math.nan if v is None else v


def _unit(r: dict) -> Unit:
    """(draw, grid point) of a row: its ``grid`` column, or from its id (``d0007-g01-s2``:
    tables written before the column)."""
    g = r.get("grid")
    if g in (None, ""):
        m = re.search(r"-g(\d+)-", str(r.get("id", "")))
        g = m.group(1) if m else 0
    return int(r["draw"]), int(g)


def summarize(out: str | Path, baseline: str | None = None) -> tuple[str, dict]:
    """The paired comparison of a sweep's settings: a text table and its numbers. The
    statistics are over every draw at every grid point (paired across settings), then per grid
    point when there are several (``stats["per grid point"]``)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (e.g. never away)
        return _summarize(Path(out), baseline)


def _summarize(out: Path, baseline: str | None) -> tuple[str, dict]:
    rows = _read_table(out)
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    if baseline is not None and baseline not in settings:
        raise unknown_key("--baseline", baseline, settings)
    by = {s: {_unit(r): r for r in rows if r["setting"] == s} for s in settings}
    units = sorted({_unit(r) for r in rows})
    valid = [
        u for u in units if all(u in by[s] and by[s][u]["status"] in RESULTS for s in settings)
    ]
    draws = len({u[0] for u in units})
    points = sorted({u[1] for u in units})
    base = baseline or next((s for s in settings if "fuzzy" in s.lower()), settings[0])
    lines = [
        f"{len(rows)} runs: {draws} draws x {len(points)} grid points x {len(settings)} settings; "
        f"{len(valid)} of {len(units)} draw x grid point units valid for every setting "
        f"({len(units) - len(valid)} invalid: e.g. the start penetrates the obstacle)",
        f"statistics over the {len(valid)} units (each draw at each grid point), paired by unit",
        "",
    ]
    stats = _block(lines, settings, by, valid, base, "units")
    if len(points) > 1:
        labels = _grid_labels(rows, points)
        stats["per grid point"] = {}
        for g in points:
            at = [u for u in valid if u[1] == g]
            lines += ["", f"grid point {g} ({labels[g]}): {len(at)} draws valid for every setting"]
            stats["per grid point"][labels[g]] = _block(lines, settings, by, at, base, "draws")
    return "\n".join(lines), stats


def _grid_labels(rows: list[dict], points: list[int]) -> dict[int, str]:
    """Each grid point's values (``controller.Np=5``): the param columns constant within a
    grid point that differ between grid points (a drawn field varies within one)."""
    params = [c for c in rows[0] if c.startswith("param:")]
    groups = {g: [r for r in rows if _unit(r)[1] == g] for g in points}
    keys = []
    for c in params:
        per = {g: {r.get(c) for r in grp} for g, grp in groups.items()}
        if (
            all(len(v) == 1 for v in per.values())
            and len({next(iter(v)) for v in per.values()}) > 1
        ):
            keys.append(c)
    return {
        g: ", ".join(f"{c[len('param:') :]}={groups[g][0].get(c)}" for c in keys) or f"g{g:02d}"
        for g in points
    }


def _block(
    lines: list[str], settings: list[str], by: dict, units: list[Unit], base: str, what: str
) -> dict:
    """The table of ``settings`` over ``units`` and the paired comparisons with ``base``,
    appended to ``lines``; their numbers."""
    lines.append(
        f"{'setting':<14} {'RMS median':>10} {'IQR':>15} {'RMS away':>9} {'collide':>8} "
        f"{'clear med':>9} {'clear min':>9} {'at t':>6}   [mm, s; collide = runs with any "
        "contact; at t: when the worst run's minimum occurs]"
    )
    stats: dict[str, Any] = {}
    for s in settings:
        st = stats[s] = _setting_stats([by[s][u] for u in units])
        q1, q3 = st["rms_iqr_mm"]
        lines.append(
            f"{s:<14} {st['rms_median_mm']:>10.1f} {f'[{q1:.1f}, {q3:.1f}]':>15} "
            f"{st['rms_away_median_mm']:>9.1f} {st['runs_with_collision']:>4d}/{st['n']:<3d} "
            f"{st['clearance_median_mm']:>9.1f} {st['clearance_min_mm']:>9.1f} "
            f"{st['clearance_min_time_s']:>6.1f}"
        )
    lines.append("")
    for s in settings:
        if s != base:
            p = stats[f"{base} vs {s}"] = _paired(
                [by[base][u] for u in units], [by[s][u] for u in units]
            )
            lines.append(
                f"paired, {base} vs {s}: lower RMS in {100 * p['share_lower_rms']:.0f} % of "
                f"{what} ({100 * p['share_lower_rms_both_collision_free']:.0f} % of those where "
                f"neither collides), median difference {p['median_rms_difference_mm']:+.1f} mm"
            )
    return stats


def _setting_stats(rows: list[dict]) -> dict:
    """One setting's numbers over its rows (one per unit)."""
    rms = np.array([_f(r["rms_tracking_error_m"]) for r in rows]) * 1e3
    away = np.array([_f(r["rms_tracking_error_away_m"]) for r in rows]) * 1e3
    col = np.array([_f(r["collisions"]) for r in rows])
    clr = np.array([_f(r["min_clearance_m"]) for r in rows]) * 1e3
    clr_t = np.array([_f(r.get("min_clearance_time_s")) for r in rows])
    worst = int(np.nanargmin(clr)) if np.isfinite(clr).any() else None
    q1, q3 = np.nanpercentile(rms, [25, 75]) if len(rms) else (math.nan, math.nan)

    def med(v: np.ndarray) -> float:
        return float(np.nanmedian(v)) if len(v) else math.nan

    return {
        "rms_median_mm": med(rms),
        "rms_iqr_mm": [float(q1), float(q3)],
        "rms_away_median_mm": med(away),
        "runs_with_collision": int(np.sum(col > 0)),
        "clearance_median_mm": med(clr),
        "clearance_min_mm": float(np.nanmin(clr)) if len(clr) else math.nan,
        "clearance_min_time_s": float(clr_t[worst]) if worst is not None else math.nan,
        "clearance_time_median_s": med(clr_t) if np.isfinite(clr_t).any() else math.nan,
        "n": len(rows),
    }


def _paired(rows_a: list[dict], rows_b: list[dict]) -> dict:
    """The baseline's rows against another setting's, unit by unit."""
    a = np.array([_f(r["rms_tracking_error_m"]) for r in rows_a])
    b = np.array([_f(r["rms_tracking_error_m"]) for r in rows_b])
    ca = np.array([_f(r["collisions"]) > 0 for r in rows_a], dtype=bool)
    cb = np.array([_f(r["collisions"]) > 0 for r in rows_b], dtype=bool)
    clear = ~ca & ~cb
    return {
        "share_lower_rms": float(np.mean(a < b)) if len(a) else math.nan,
        "share_lower_rms_both_collision_free": float(np.mean(a[clear] < b[clear]))
        if clear.any()
        else math.nan,
        "median_rms_difference_mm": float(np.nanmedian(a - b) * 1e3) if len(a) else math.nan,
        "n": len(a),
    }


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
