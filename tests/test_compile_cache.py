"""The compile cache under concurrency: processes that need the same solver library at once
(a sweep's workers, pytest-xdist's) compile it once; the others wait and load it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="file locks are POSIX here")

_BUILD = textwrap.dedent(
    """
    import casadi as ca
    from mjnmpc.control.backends.condensed_codegen import compile_library
    x = ca.SX.sym("x", 3)
    f = ca.Function("lock_probe", [x], [ca.sin(x) * {salt}])
    lib = compile_library([f], n=3, c_loop=False)
    print(lib.path, lib.cache_hit)
    """
)


def test_concurrent_builds_of_one_library_compile_it_once(tmp_path):
    cc = tmp_path / "cc"  # the system compiler, counting its calls
    log = tmp_path / "calls"
    real = subprocess.run(["sh", "-c", "command -v gcc || command -v cc"], capture_output=True)
    if real.returncode != 0:
        pytest.skip("no C compiler")
    cc.write_text(
        f'#!/bin/sh\necho x >> "{log}"\nsleep 1\nexec {real.stdout.decode().strip()} "$@"\n'
    )
    cc.chmod(0o755)
    env = {**os.environ, "CC": str(cc), "MJNMPC_CACHE": str(tmp_path / "cache")}
    code = _BUILD.format(salt=1.5)
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len({o[0] for o in outs}) == 1 and Path(outs[0][0]).is_file()
    assert log.read_text().count("x") == 1  # one compile; two processes waited for it
    assert sorted(o[1] for o in outs) == ["False", "True", "True"]
