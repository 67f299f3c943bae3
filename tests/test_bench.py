"""The benchmark runs end to end and reports every key the README and issue name (no timing
thresholds here: those are judged from the benchmark's output, not in tests)."""

import json
import subprocess
import sys


def test_bench_quick_json_has_every_key():
    """The CLI end to end on the paper section (the replay code every solver section shares)
    and the build times: every key. paper_fuzzy, extended and arm7 are the same code on other
    settings; horizon, scale and the render have tests of their own (below,
    tests/test_bench_scale.py, tests/test_render.py)."""
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", "bench", "--quick", "--json", "--only", "paper,build"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    b = json.loads(p.stdout)
    assert "horizon" not in b and "scale" not in b and "extended" not in b
    for section in ("paper",):
        s = b[section]
        for key in ("solve_ms", "ipopt_ms"):
            assert {"median", "p95", "max"} <= set(s[key]) and s[key]["median"] > 0
        assert s["speedup"] > 0 and s["same_optimum"]["instances"] > 0
        assert s["speedup_vs_closed_loop_times"] > 0 and s["replay_ms"]["median"] > 0
        # the replay is the loop's own problem from the loop's warm start: the same solution
        assert s["replay_reproduces_loop_max_du_V"] == 0.0
        assert s["per_nlp_solve"]["ours_ms"]["n"] >= s["replay_ms"]["n"]
        assert s["failures"] == 0
    assert b["closed_loop"]["realtime_factor"] > 0
    assert set(b["closed_loop"]["share"]) == {"solver", "controller_glue", "mujoco", "loop_glue"}
    assert b["build_s"]["cold"] > b["build_s"]["warm"] > 0 and b["build_s"]["warm_cache_hit"]
    assert "render" not in b and "arm7" not in b


def test_bench_only_names_the_allowed_sections():
    """An unknown section is one line naming the field and the allowed names."""
    p = subprocess.run(
        [sys.executable, "-m", "mjnmpc.cli", "bench", "--only", "paper,nope"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = (p.stdout + p.stderr).strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "--only" in lines[0] and "scale" in lines[0]


def test_bench_horizon_cell_has_every_key(tmp_path):
    """The horizon section (#15) on its smallest cell, quick: ours, IPOPT and fatrop replayed on
    the same recorded instances; the keys the README and issue name, and its figure."""
    from mjnmpc.studies.bench.horizon import horizon_cells, horizon_section, plot_horizon

    cells = horizon_cells()
    assert len(cells) == 11 and (5, 5) in cells and (40, 40) in cells  # Nc = 5 = Np once
    h = horizon_section(True, cells=[(5, 1)], duration=4.0)
    c = h["Np=5,Nc=1"]
    for key in ("solve_ms", "ipopt_ms", "fatrop_ms"):
        assert c[key]["median"] > 0
    assert c["speedup"] > 0 and c["speedup_vs_fatrop"] > 0
    assert 3 <= c["replayed"] <= c["samples"] and c["failures"] == 0
    assert c["same_optimum_ipopt"]["instances"] > 0
    plot_horizon(h, tmp_path / "horizon.png")
    assert (tmp_path / "horizon.png").stat().st_size > 0
