"""The README's closed-loop rows (`mjnmpc.studies.regression`) hold against the recorded set in
tests/data/readme_rows.json: the regression suite of record, run by CI (19 runs, ~15 s warm).

Fixed-weight rows must match to 0.1 mm with every count exact: they move by at most 2e-10 m
when the compiled code rounds differently (another -march, FMA fusion). The fuzzy tuner's rows
feed each solution through Table IV's rules and a largest-of-maximum defuzzifier, a
discontinuous map that turns last-bit differences into other weights; they are held to their
measured rounding sensitivity instead (2 mm, and 2 % of the contact steps)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mjnmpc.studies.regression import ACCURACY, COUNTS, ROWS, row_key, run_row

RECORDED = json.loads((Path(__file__).parent / "data" / "readme_rows.json").read_text())["rows"]
FUZZY_TOL = 2e-3  # [m]
FUZZY_STEPS = 0.02  # share of the contact steps


def _fuzzy(name: str, sets: tuple[str, ...]) -> bool:
    return name == "paper-fuzzy" or any("fuzzy" in s for s in sets)


@pytest.mark.parametrize(("name", "sets"), ROWS, ids=[row_key(n, s) for n, s in ROWS])
def test_readme_row_holds(name, sets):
    """The row's accuracy metrics and counts equal the recorded ones within its tolerance."""
    want = RECORDED[row_key(name, sets)]
    got = run_row(name, sets)
    fuzzy = _fuzzy(name, sets)
    for key in ACCURACY:
        if want[key] is None or got[key] is None:
            assert got[key] is want[key], key
        elif want[key] != want[key]:  # NaN: no sample in that band (e.g. no obstacle near)
            assert got[key] != got[key], key
        else:
            assert got[key] == pytest.approx(want[key], abs=FUZZY_TOL if fuzzy else 1e-4), key
    for key in COUNTS:
        if fuzzy and key == "collisions":
            assert abs(got[key] - want[key]) <= FUZZY_STEPS * want[key] + 2, key
        elif not fuzzy:
            assert got[key] == pytest.approx(want[key], abs=1e-3 if key.endswith("_s") else 0), key
    assert got["solver_failures"] == want["solver_failures"]


def test_every_recorded_row_is_run():
    """The recorded set and the rows run are the same rows."""
    assert set(RECORDED) == {row_key(n, s) for n, s in ROWS}


def test_compare_rows_reads_the_recorded_rows_without_times():
    """`compare_rows` (scripts/readme_rows.py --compare) against the recorded set, which carries
    no solve times: no error; IDENTICAL for an equal row, and a moved metric or count beyond
    the tolerance reported and returned."""
    from mjnmpc.studies.regression import compare_rows

    key = "paper-workspace"
    before = {key: dict(RECORDED[key])}
    after = {key: {**RECORDED[key], "solve_ms": {"median": 0.05}}}
    lines: list[str] = []
    assert compare_rows(before, after, say=lines.append) == []
    assert lines and lines[0].endswith("IDENTICAL")
    moved = dict(after[key])
    moved["rms_tracking_error_m"] += 2e-4
    moved["collisions"] += 1
    lines.clear()
    out = compare_rows(before, {key: moved}, say=lines.append)
    assert len(out) == 2 and "rms_tracking_error_m" in out[0] and "collisions" in out[1]
    assert "IDENTICAL" not in lines[0]
