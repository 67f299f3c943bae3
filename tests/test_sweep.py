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

from mjnmpc.sweep import TIMING_COLUMNS, expand, load_sweep, run_sweep, summarize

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
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        s2 = run_sweep(spec, tmp_path / "dask", executor=client.get_executor())
        # and the command line's --scheduler path, on the same cluster
        (tmp_path / "spec.toml").write_text(SPEC)
        p = subprocess.run([sys.executable, "-m", "mjnmpc.cli", "sweep", str(tmp_path / "spec.toml"),
                            "--out", str(tmp_path / "cli"), "--scheduler", cluster.scheduler_address],
                           capture_output=True, text=True, timeout=600)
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
    p = subprocess.Popen([sys.executable, "-m", "mjnmpc.cli", "sweep", str(tmp_path / "tiny.toml"),
                          "--out", str(out), "--workers", "1"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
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
        p = subprocess.run([sys.executable, "-m", "mjnmpc.cli", "sweep", str(tmp_path / name),
                            "--out", str(tmp_path / "o")], capture_output=True, text=True)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and field in lines[0], p.stderr
