"""Fixed against fuzzy NMPC on the same scenarios (``mjnmpc compare``): the paper's comparison
of Section VI, run through the API (`mjnmpc.api.run`)."""

from __future__ import annotations

from collections.abc import Sequence

from mjnmpc.api import load_scenario, run
from mjnmpc.errors import ConfigError, RunInterrupted

__all__ = ["COMPARE_SETTINGS", "DEFAULT_SCENARIOS", "compare", "format_compare"]

COMPARE_SETTINGS = (  # the paper's fixed weights (Q = 10; R = 0.8 and 1.3) and its fuzzy tuning
    ("fixed R=0.8", ['controller.kind="fixed"', "controller.R=0.8"]),
    ("fixed R=1.3", ['controller.kind="fixed"', "controller.R=1.3"]),
    ("fuzzy", ['controller.kind="fuzzy"']),
)
DEFAULT_SCENARIOS = ("paper-workspace", "paper-on-path")  # the paper's two cases (Figs. 4-9)


def compare(
    scenarios: Sequence[str] = DEFAULT_SCENARIOS, overrides: Sequence[str] = ()
) -> list[dict]:
    """Run fixed (Q = 10, R = 0.8 and 1.3) and fuzzy NMPC on each scenario.

    Args:
        scenarios: Bundled scenario names or ``.toml`` paths.
        overrides: ``"section.key=value"`` strings (as ``--set``), applied to every run after
            the setting's own.

    Returns:
        One row per run: ``scenario``, ``setting`` and the run's metrics.

    Raises:
        RunInterrupted: Ctrl-C or SIGTERM: the comparison stops (its rows would be partial).
    """
    if isinstance(scenarios, str) or isinstance(overrides, str):
        raise ConfigError("compare", scenarios, "lists of names and of 'section.key=value'")
    extra = list(overrides)
    rows = []
    for name in scenarios:
        for label, sets in COMPARE_SETTINGS:
            r = run(load_scenario(name, sets + extra))
            if r.status == "interrupted":
                raise RunInterrupted("interrupted: the comparison stopped")
            rows.append({"scenario": name, "setting": label, **r.metrics.to_dict()})
    return rows


def format_compare(rows: Sequence[dict]) -> str:
    """The rows of `compare` as a text table [mm, s]."""
    head = (
        f"{'scenario':<16} {'setting':<12} {'rms mm':>8} {'max mm':>8} {'rms away':>9} "
        f"{'rms near':>9} {'min clear mm':>12} {'at t s':>7} {'collisions':>10} {'failures':>8}"
    )
    out = [head, "-" * len(head)]
    nan = float("nan")
    for r in rows:
        mc, mt = r["min_clearance_m"], r.get("min_clearance_time_s")
        out.append(
            f"{r['scenario']:<16} {r['setting']:<12} {r['rms_tracking_error_m'] * 1e3:>8.1f} "
            f"{r['max_tracking_error_m'] * 1e3:>8.1f} {r['rms_tracking_error_away_m'] * 1e3:>9.1f} "
            f"{r['rms_tracking_error_near_m'] * 1e3:>9.1f} "
            f"{(mc if mc is not None else nan) * 1e3:>12.1f} "
            f"{(mt if mt is not None else nan):>7.1f} {r['collisions']:>10d} "
            f"{r['solver_failures']:>8d}"
        )
    return "\n".join(out)
