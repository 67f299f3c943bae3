"""Sweeps: a process pool and a Dask LocalCluster give the same table; a killed sweep resumes with
only the missing runs; failing runs are recorded; bad sweep files are one-line errors."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjnmpc.studies.sweep.run import TIMING_COLUMNS, run_sweep
from mjnmpc.studies.sweep.spec import expand, load_sweep
from mjnmpc.studies.sweep.summary import summarize

SPEC = """
name = "tiny"
base = "paper-on-path"
seed = 3
draws = 3
set = ["duration=2.0", "controller.codegen=false"]  # the sweep machinery under test: CasADi's VM
[random]
"obstacles.0.centre" = { uniform = [[0.55, -0.30, -0.25], [0.85, 0.30, 0.25]] }
"obstacles.0.radius" = { uniform = [0.03, 0.06] }
[grid]
"controller.Np" = [4, 5]
[[settings]]
label = "fixed R=0.8"
set = ['controller.kind="fixed"', "controller.R=0.8"]
[[settings]]
label = "fuzzy"
set = ['controller.kind="fuzzy"']
"""


@pytest.fixture()
def spec(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(SPEC)
    return load_sweep(p)


def _table(out):
    with open(Path(out) / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def test_expansion_is_deterministic(spec):
    """draws x grid x settings runs with stable ids, the same draws every time."""
    a, b = expand(spec), expand(spec)
    assert len(a) == 3 * 2 * 2 and a == b
    assert len({r["id"] for r in a}) == len(a)
    # every setting sees the same obstacle for a given draw and grid point
    assert a[0]["params"] == a[1]["params"] and a[0]["setting"] != a[1]["setting"]


def test_process_pool_and_dask_give_the_same_table(tmp_path):
    """The bundled fuzzy-vs-fixed sweep (its first 4 draws, 3 s runs, 4 settings) on a local process pool and
    on a Dask LocalCluster: identical rows (timing columns aside), invalid draws recorded. (The
    solver in CasADi's VM: the executors are under test, not the compiled solver, whose shape
    no other test needs.)"""
    from dask.distributed import Client, LocalCluster

    spec = load_sweep("fuzzy-vs-fixed")
    spec.draws = 4
    spec.common = ["duration=3.0", "controller.codegen=false"]
    s1 = run_sweep(spec, tmp_path / "pool", workers=2)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        s2 = run_sweep(spec, tmp_path / "dask", executor=client.get_executor())
        # and the command line's --scheduler path, on the same cluster
        (tmp_path / "spec.toml").write_text(SPEC)
        p = subprocess.run(
            [
                sys.executable,
                "-m",
                "mjnmpc.cli",
                "sweep",
                str(tmp_path / "spec.toml"),
                "--out",
                str(tmp_path / "cli"),
                "--scheduler",
                cluster.scheduler_address,
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert p.returncode == 0, p.stderr[-1500:]
    assert s1["ran"] == s2["ran"] == 4 * len(spec.settings) == 16
    assert len(_table(tmp_path / "cli")) == 12  # the tiny SPEC: 3 draws x 2 grid x 2 settings
    t1, t2 = _table(tmp_path / "pool"), _table(tmp_path / "dask")
    assert t1 == t2
    assert {r["status"] for r in t1} >= {"completed"}  # the sweep ran real simulations
    assert [r["draw"] for r in t1[:4]] == ["0"] * 4  # the same draws as the full sweep's
    text, stats = summarize(tmp_path / "pool")
    assert "paired, fuzzy vs fixed R=0.8" in text and stats["fuzzy"]["n"] >= 1


def test_killed_sweep_resumes_with_only_the_missing_runs(spec, tmp_path):
    """SIGKILL a sweep after a few runs; the rerun skips them and completes the rest."""
    out = tmp_path / "out"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mjnmpc.cli",
            "sweep",
            str(tmp_path / "tiny.toml"),
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "runs").glob("*.json"))) < 3:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    done = {f.stem for f in (out / "runs").glob("*.json")}
    assert 3 <= len(done) < 12
    for f in (out / "runs").glob("*.json"):  # every result is whole (written atomically) ...
        json.loads(f.read_text())
    # ... though a kill mid-write can leave its temporary file (as this one): the rerun
    # removes it
    (out / "runs" / ".d0000-g00-s0.abc123.tmp").write_text('{"id": "d0000-g0')
    s = run_sweep(spec, out, workers=2)
    assert s["skipped"] == len(done) and s["ran"] == 12 - len(done)
    assert len(_table(out)) == 12
    assert not list(out.glob("**/.*.tmp"))


def test_bad_sweep_files_are_one_line_errors(tmp_path):
    (tmp_path / "a.toml").write_text(SPEC.replace("draws = 3", "drawz = 3"))
    (tmp_path / "b.toml").write_text(SPEC.replace('base = "paper-on-path"', "base = 3"))
    for name, field in (("a.toml", "sweep"), ("b.toml", "base"), ("missing.toml", "SPEC")):
        p = subprocess.run(
            [
                sys.executable,
                "-m",
                "mjnmpc.cli",
                "sweep",
                str(tmp_path / name),
                "--out",
                str(tmp_path / "o"),
            ],
            capture_output=True,
            text=True,
        )
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and field in lines[0], p.stderr


class _InProcess:
    """A synchronous executor: runs each task at submit (fast; no worker processes)."""

    def submit(self, fn, *args):
        from concurrent.futures import Future

        fut = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # pragma: no cover - run_one records its own errors
            fut.set_exception(exc)
        return fut


KEEP = """
name = "keep"
base = "free"
set = ["duration=1.0"]
keep_logs = true
[grid]
"path.speed" = [0.03, 5.0]
"""


def test_keep_logs_writes_each_runs_outputs(tmp_path):
    """keep_logs = true writes log.npz, metrics.json and plant.mjb.gz per run into
    OUT/runs/RUN/, which mjnmpc plot reads; warnings are recorded with the run; the table is
    unchanged by the folders."""
    (tmp_path / "keep.toml").write_text(KEEP)
    spec = load_sweep(tmp_path / "keep.toml")
    assert spec.keep_logs
    out = tmp_path / "out"
    s = run_sweep(spec, out, executor=_InProcess())
    assert s["ran"] == 2 and s["counts"]["completed"] == 2
    for rid in ("d0000-g00-s0", "d0000-g01-s0"):
        for f in ("log.npz", "metrics.json", "plant.mjb.gz"):
            assert (out / "runs" / rid / f).stat().st_size > 0
    import json

    rec = json.loads((out / "runs" / "d0000-g01-s0.json").read_text())
    assert rec["log_dir"] == "runs/d0000-g01-s0"
    assert any(w.startswith("path: asks for a tool speed of 5 m/s") for w in rec["warnings"])
    assert json.loads((out / "runs" / "d0000-g00-s0.json").read_text())["warnings"] == []
    assert len(_table(out)) == 2
    from mjnmpc.cli import main

    assert main(["plot", str(out / "runs" / "d0000-g00-s0"), "--out", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig" / "path.png").stat().st_size > 1000


def test_summary_refuses_an_unknown_baseline(tmp_path):
    """summarize(baseline=...) with no such setting: a one-line ConfigError naming the
    settings (and the nearest)."""
    from mjnmpc.errors import ConfigError

    (tmp_path / "results.csv").write_text(
        "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m\n"
        "a,0,fixed R=0.8,completed,0.01,0.01,0,0.1\nb,0,fuzzy,completed,0.02,0.02,0,0.1\n"
    )
    with pytest.raises(ConfigError) as e:
        summarize(tmp_path, "fuzy")
    assert (
        str(e.value)
        == "--baseline: got 'fuzy'; expected one of ['fixed R=0.8', 'fuzzy']; did you mean 'fuzzy'?"
    )


@pytest.mark.parametrize(
    "change,message",
    [
        (
            ("draws = 3", "drawz = 3"),
            "sweep: got 'drawz'; expected one of ['base', 'description', "
            "'draws', 'grid', 'keep_logs', 'name', 'random', 'seed', 'set', 'settings']; did you mean 'draws'?",
        ),
        (("seed = 3", "seed = 3.5"), "seed: got 3.5; expected an integer >= 0"),
        (
            ("draws = 3", "draws = 0"),
            "draws: got 0; expected an integer >= 1 when [random] is given",
        ),
        (
            ('label = "fuzzy"', 'label = "fixed R=0.8"'),
            "settings[1].label: got 'fixed R=0.8'; expected a label no other setting has",
        ),
        (
            ("{ uniform = [0.03, 0.06] }", "{ uniform = [0.03, [0.06]] }"),
            'random."obstacles.0.radius".uniform: got [0.03, [0.06]]; expected [a, b]: two numbers or two lists of equal length',
        ),
        (
            ("{ uniform = [0.03, 0.06] }", "{ uniform = [0.06, 0.03] }"),
            'random."obstacles.0.radius".uniform: got [0.06, 0.03]; expected [lo, hi] with lo <= hi '
            "(each entry)",
        ),
        (
            ("{ uniform = [0.03, 0.06] }", "{ normal = [0.05, -0.01] }"),
            'random."obstacles.0.radius".normal: got [0.05, -0.01]; expected [mean, sd] with sd >= 0 '
            "(each entry)",
        ),
        (
            ("{ uniform = [0.03, 0.06] }", "{ uniformly = [0.03, 0.06] }"),
            "random.\"obstacles.0.radius\": got {'uniformly': [0.03, 0.06]}; expected { uniform = [lo, hi] }, "
            "{ choice = [...] } or { normal = [mean, sd] }",
        ),
        (
            ('set = ["duration=2.0", ', 'set = ["duration", '),
            "set[0]: got 'duration'; expected 'section.key=value'",
        ),
        (
            ('"controller.Np" = [4, 5]', '"controller.Np" = []'),
            'grid."controller.Np": got []; expected a list of 1 to 1000 values',
        ),
        (
            ('label = "fuzzy"', 'label = "fuzzy"\nkeep = true'),
            "settings[1]: got 'keep'; expected one of ['label', 'set']",
        ),
        (
            ('base = "paper-on-path"', 'base = "paper-on-path"\nkeep_logs = "yes"'),
            "keep_logs: got 'yes'; expected true or false: write each run's log.npz, metrics.json and "
            "plant.mjb.gz to OUT/runs/RUN/",
        ),
    ],
)
def test_bad_specs_name_the_field(tmp_path, change, message):
    """The sweep spec's schema: one line naming the field, the value and what is allowed."""
    from mjnmpc.errors import ConfigError

    p = tmp_path / "s.toml"
    p.write_text(SPEC.replace(*change))
    with pytest.raises(ConfigError) as e:
        load_sweep(p)
    assert str(e.value) == message


def test_spec_integers_accept_integral_floats(tmp_path):
    """seed = 3.0 and draws = 3.0 are the integers 3, as in scenario files."""
    p = tmp_path / "s.toml"
    p.write_text(SPEC.replace("seed = 3", "seed = 3.0").replace("draws = 3", "draws = 3.0"))
    spec = load_sweep(p)
    assert (spec.seed, spec.draws) == (3, 3) and type(spec.seed) is int
    assert expand(spec) == expand(load_sweep(_write(tmp_path, SPEC)))


def _write(tmp_path, text):
    p = tmp_path / "plain.toml"
    p.write_text(text)
    return p


GRID = """
name = "grid"
base = "free"
seed = 1
draws = 3
set = ["duration=1.0", "controller.codegen=false"]
[random]
"controller.Q" = { uniform = [9.0, 11.0] }
[grid]
"path.speed" = [0.03, 0.04]
[[settings]]
label = "R=0.8"
set = ["controller.R=0.8"]
[[settings]]
label = "R=0"
set = ["controller.R=0.0"]
"""


def _grid_sweep(tmp_path, text=GRID, **kw):
    p = tmp_path / "grid.toml"
    p.write_text(text)
    lines = []
    s = run_sweep(
        load_sweep(p), tmp_path / "out", executor=_InProcess(), progress=lines.append, **kw
    )
    return s, lines


def test_summary_counts_every_grid_point(tmp_path):
    """A [grid] of 2 points x 3 draws: the summary's counts cover all 6 completed runs per
    setting (paired by draw x grid point), then each grid point's 3, and it says so."""
    s, _ = _grid_sweep(tmp_path)
    assert s["counts"]["completed"] == 12
    text, stats = summarize(tmp_path / "out")
    assert stats["R=0.8"]["n"] == stats["R=0"]["n"] == 6
    assert stats["R=0.8 vs R=0"]["n"] == 6
    per = stats["per grid point"]
    assert sorted(per) == ["path.speed=0.03", "path.speed=0.04"]
    assert all(per[g][k]["n"] == 3 for g in per for k in ("R=0.8", "R=0"))
    assert "6 of 6 draw x grid point units valid for every setting" in text
    assert "grid point 1 (path.speed=0.04): 3 draws valid" in text


def test_a_renamed_setting_is_kept_on_resume_in_one_line(tmp_path):
    """Renaming a setting's label (the same overrides) between invocations: its runs are kept,
    relabelled in the table and the records, said in one line; the new label is a baseline."""
    _grid_sweep(tmp_path)
    s, lines = _grid_sweep(tmp_path, GRID.replace('label = "R=0"', 'label = "R zero"'))
    assert s["ran"] == 0 and s["skipped"] == 12
    assert lines[0] == "setting 'R=0' is now 'R zero' (the same overrides): 6 runs kept"
    assert {r["setting"] for r in _table(tmp_path / "out")} == {"R=0.8", "R zero"}
    text, _ = summarize(tmp_path / "out", "R zero")
    assert "paired, R zero vs R=0.8" in text


def test_keep_logs_on_a_resumed_sweep_writes_the_done_runs_logs(tmp_path):
    """--keep-logs on a sweep resumed after runs without logs runs those again (deterministic:
    the same results) and writes their logs; the first line says why they run again."""
    first, _ = _grid_sweep(tmp_path)
    before = {r["id"]: r["rms_tracking_error_m"] for r in _table(tmp_path / "out")}
    s, lines = _grid_sweep(tmp_path, keep_logs=True)
    assert s["ran"] == 12 and "12 done before without logs run again to keep them" in lines[0]
    for rid in before:
        assert (tmp_path / "out" / "runs" / rid / "log.npz").is_file()
    assert {r["id"]: r["rms_tracking_error_m"] for r in _table(tmp_path / "out")} == before
    s, lines = _grid_sweep(tmp_path, keep_logs=True)
    assert s["ran"] == 0


def test_an_invalid_runs_reason_is_printed_whole_once(tmp_path):
    """The progress line gives an invalid run's reason whole the first time it occurs; the
    next run stopped by the same reason names the first."""
    _, lines = _grid_sweep(
        tmp_path, GRID.replace('"path.speed" = [0.03, 0.04]', '"path.speed" = [0.03, 50.0]')
    )
    invalid = [line for line in lines if ": invalid, " in line]
    assert len(invalid) == 6
    reason = "path.speed: got 50.0; expected a number in (0, 10] [m/s]"
    whole = [line for line in invalid if reason in line]
    assert len(whole) == 1 and len(reason) > 50
    first = whole[0].split()[1]  # the run that printed it
    assert sum(f"the same reason as {first}" in line for line in invalid) == 5


def test_summary_refuses_tables_it_cannot_read_in_one_line(tmp_path):
    """sweep-summary on a header-only results.csv, or one with a metric that is no number: one
    line naming the file and the row (empty cells and nan are numbers' absence, read as such)."""
    from mjnmpc.errors import ConfigError

    head = "id,draw,setting,status,rms_tracking_error_m,rms_tracking_error_away_m,collisions,min_clearance_m\n"
    (tmp_path / "results.csv").write_text(head)
    with pytest.raises(ConfigError, match=r"at least one run \(it has only its header\)$"):
        summarize(tmp_path)
    (tmp_path / "results.csv").write_text(head + "a,0,x,completed,abc,nan,0,0.1\n")
    with pytest.raises(ConfigError, match=r"row 2: rms_tracking_error_m 'abc' is not a number\)$"):
        summarize(tmp_path)
    (tmp_path / "results.csv").write_text(
        head + "a,0,x,completed,0.01,nan,0,0.1\nb,1,x,invalid,,,,\n"
    )
    _, stats = summarize(tmp_path)
    assert stats["x"]["n"] == 1 and stats["x"]["rms_median_mm"] == pytest.approx(10.0)


def test_an_empty_scheduler_is_refused_in_one_line(tmp_path):
    """--scheduler "" is a one-line error before anything runs, not a silent local run."""
    from mjnmpc.errors import ConfigError

    p = tmp_path / "grid.toml"
    p.write_text(GRID)
    with pytest.raises(ConfigError, match=r"^--scheduler: got ''; expected a Dask scheduler"):
        run_sweep(load_sweep(p), tmp_path / "out", scheduler="")
    assert not (tmp_path / "out").exists()
