"""Sweeps: a process pool and a Dask LocalCluster give the same table; a killed sweep resumes with
only the missing runs; failing runs are recorded; bad sweep files are one-line errors."""

import csv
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
set = ["duration=2.0"]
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
    on a Dask LocalCluster: identical rows (timing columns aside), invalid draws recorded."""
    from dask.distributed import Client, LocalCluster

    spec = load_sweep("fuzzy-vs-fixed")
    spec.draws = 4
    spec.common = ["duration=3.0"]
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
    assert not list((out / "runs").glob("*.tmp"))  # no half-written result survived
    s = run_sweep(spec, out, workers=2)
    assert s["skipped"] == len(done) and s["ran"] == 12 - len(done)
    assert len(_table(out)) == 12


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
            ("{ uniform = [0.03, 0.06] }", "{ uniformly = [0.03, 0.06] }"),
            "random.\"obstacles.0.radius\": got {'uniformly': [0.03, 0.06]}; expected { uniform = [lo, hi] }, "
            "{ choice = [...] } or { normal = [mean, sd] }",
        ),
        (
            ('set = ["duration=2.0"]', 'set = ["duration"]'),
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
