"""The condensed SQP's code generation: its CasADi functions (and, for up to ``C_LOOP_MAXN``
decision variables, the SQP loop of `csqp.c`) as one C library, compiled once with the
system's C compiler and cached by the hash of its source, flags, CasADi version and CPU
(`compile_library`); the loop's ctypes entry point (`CSqp`).

The cache is ``$MJNMPC_CACHE``, else ``$XDG_CACHE_HOME/mjnmpc``, else ``~/.cache/mjnmpc``
(`mjnmpc.cache.cache_dir`). Without a compiler, or if the compile fails, a warning says so and
the functions stay in CasADi's virtual machine.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from mjnmpc.cache import cache_dir, cpu_model, entry_lock
from mjnmpc.control.backends.condensed_build import SMALL
from mjnmpc.control.backends.lanes import replace_bodies

__all__ = [
    "CFLAGS",
    "CFLAGS_LARGE",
    "LARGE_SOURCE",
    "C_LOOP_MAXN",
    "CSQP_SOURCE",
    "C_STATUS",
    "CSqp",
    "SqpArgs",
    "Library",
    "compile_library",
    "compiler",
    "compiler_version",
    "install_library",
    "run_compiler",
    "c_maxn",
    "lanes_enabled",
    "inline_min_max",
]

# -O3 -march=native against -O1, measured side by side on one closed loop's own instances
# (cold builds; the sources with the 8 obstacle slots and the stage variants, csqp.c included):
# the paper's shape (Np = 5, Nc = 1, 818 kB of C) 0.065 against 0.075 ms a solve for 8.1 against
# 5.7 s of compile; Np = Nc = 5 (1.09 MB, 1.21 MB with min_clearance) 0.33 against 0.39 ms
# for 9.4 against 6.4 s. Larger sources (more slots, the 7-joint arm: 1.8 and 2.5 MB for the
# bundled workcells) take -O1,
# whose compile time grows more slowly. The cache key includes the CPU model, so a cache is
# never shared across CPUs.
# -fno-semantic-interposition: the generated code's helpers (casadi_sq, casadi_mtimes, ...) are
# global functions, which -fPIC alone calls through the PLT and never inlines (the stage's 468
# casadi_sq calls, one PLT jump each, were 4 % of a rs_panda solve). Measured side by side on
# the closed loops' own instances, the libraries with and without the flag in one process:
# rs_panda 1.18x, the paper's shape 1.19x, Np = Nc = 5 1.17x (the moves within 1.2e-10 V:
# gcc now fuses the inlined products into FMAs). The peer compiles with these flags too
# (`mjnmpc.studies.bench.peer.CFLAGS`): 1.10x on the paper's shape.
CFLAGS = ("-O3", "-march=native", "-fno-semantic-interposition", "-shared", "-fPIC")
# flags a compiler may not know (an old clang): the compile is tried again without them
OPTIONAL_FLAGS = ("-fno-semantic-interposition",)
CFLAGS_LARGE = ("-O1", "-fno-semantic-interposition", "-shared", "-fPIC")
LARGE_SOURCE = 1_300_000  # [bytes]
# CasADi's generated casadi_fmax / casadi_fmin call C99's fmax / fmin, which gcc does not
# inline without -ffinite-math-only (a libm call each: the capsule-segment projections' clamps,
# 451 calls in the paper's source). `inline_min_max` gives them C99's semantics inline: a NaN
# argument yields the other one; of -0 and +0 either may come (unspecified, and gcc, taking fmax
# as commutative, may swap libm's arguments), here the second, as glibc's maxsd / minsd. The same
# values (tests/test_codegen_min_max.py); the paper's solves the same to the bit.
LIBM_MIN_MAX = {
    "  return fmax(x, y);\n": "  return x != x ? y : (y != y ? x : (x > y ? x : y));\n",
    "  return fmin(x, y);\n": "  return x != x ? y : (y != y ? x : (x < y ? x : y));\n",
}
# Up to this many decision variables the whole SQP loop runs in C (csqp.c): Nc nq <= 64 covers
# the 7-joint arm at Nc = 5 (35) and the paper arm at Nc = Np = 16. csqp.c's work arrays are on
# the stack, sized at compile time (-DMJNMPC_MAXN, `c_maxn`): SMALL up to SMALL variables (the
# paper's shape: the same build as before, to the bit), else the problem's own n -- at most
# 139 kB of stack at n = 64 (gcc -fstack-usage). Larger problems keep the Python loop with DAQP.
C_LOOP_MAXN = 64
CSQP_SOURCE = Path(__file__).with_name("csqp.c")
# csqp.c's return codes
C_STATUS = {
    0: "Solve_Succeeded",
    1: "Solve_Succeeded (no further decrease)",
    2: "Maximum_Iterations_Exceeded",
    3: "non-finite function value",
    4: "QP failed (dual active set)",
    5: "line search failed",
    6: "bad problem size",
    7: "out of memory",
}


class SqpArgs(ctypes.Structure):
    """csqp.c's ``SqpArgs``: `mjnmpc_sqp`'s arguments, passed as one pointer."""

    _fields_ = [
        *(
            (name, ctypes.c_int)
            for name in ("n", "m", "nq", "ns", "speed", "max_iter", "final_step")
        ),
        ("tol", ctypes.c_double),
        *((name, ctypes.c_void_p) for name in ("p", "u", "lbx", "ubx", "info")),
    ]


class CSqp:
    """``mjnmpc_sqp`` of a compiled library (csqp.c) as a ctypes function ``sqp``, and
    ``packed``, the same with its arguments in one `SqpArgs` (its address); ``dll`` keeps the
    library loaded (and gives its other entry points)."""

    def __init__(self, lib: Path) -> None:
        self.dll = ctypes.CDLL(str(lib))
        fn = self.dll.mjnmpc_sqp
        ptr = ctypes.c_void_p
        i = ctypes.c_int
        fn.argtypes = [i, i, i, i, i, ptr, ptr, ptr, ptr, ctypes.c_double, i, i, ptr]
        fn.restype = ctypes.c_int
        self.sqp: Callable[..., int] = fn
        packed = self.dll.mjnmpc_sqp_packed
        packed.argtypes = [ptr]
        packed.restype = ctypes.c_int
        self.packed: Callable[[int], int] = packed


@dataclass(frozen=True)
class Library:
    """A compiled library of the condensed SQP's functions.

    Attributes:
        path: The shared library in the cache.
        cache_hit: It was there already (not compiled now).
        c_loop: It holds csqp.c's loop too.
    """

    path: Path
    cache_hit: bool
    c_loop: bool


def lanes_enabled(lib: Path) -> bool:
    """The compiled library ``lib`` runs its steps in vector lanes (`lanes.replace_bodies`:
    built with lanes by a compiler with AVX2)."""
    try:
        fn = ctypes.CDLL(str(lib)).mjnmpc_lanes_enabled
    except AttributeError:  # built without lanes
        return False
    fn.restype = ctypes.c_int
    return bool(fn())


def c_maxn(n: int) -> int:
    """csqp.c's work-array size for n decision variables (see C_LOOP_MAXN)."""
    return SMALL if n <= SMALL else n


def compiler() -> str | None:
    """The C compiler: ``$CC``, else gcc, cc or clang on the path (None: none found)."""
    return (
        os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc") or shutil.which("clang")
    )


@functools.lru_cache(maxsize=4)
def compiler_version(cc: str) -> str:
    """The first line of ``cc --version`` (part of the cache key: a library is never reused
    across compilers), or "" if it does not say."""
    try:
        p = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    return (p.stdout.strip().splitlines() or [""])[0]


def inline_min_max(source: str) -> str:
    """``source`` (CasADi's generated C) with casadi_fmax's and casadi_fmin's libm calls
    replaced by the inline expressions of `LIBM_MIN_MAX` (a source without them unchanged)."""
    for call, inline in LIBM_MIN_MAX.items():
        source = source.replace(call, inline)
    return source


def compile_library(
    functions: Sequence[ca.Function],
    n: int,
    c_loop: bool,
    lanes: Mapping[str, str] | None = None,
) -> Library | None:
    """The C library of ``functions`` for ``n`` decision variables, with csqp.c's loop if
    ``c_loop`` (and its source is there), from the cache or compiled into it; None (with a
    warning) without a compiler or if the compile fails. ``lanes``: generated functions that
    run in vector lanes where GCC compiles for AVX2 (`lanes.replace_bodies`); the flags are
    chosen by the size of the source without them, and a source above `LARGE_SOURCE`
    (compiled without ``-march=native``, so without AVX2) does not get them."""
    cc = compiler()
    if cc is None:
        warnings.warn(
            "no C compiler found: the NMPC runs in CasADi's virtual machine (slow)",
            RuntimeWarning,
            stacklevel=4,
        )
        return None
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("nmpc_solver.c", {"with_header": False})
        for fn in functions:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        sources = [Path(tmp, "nmpc_solver.c")]
        if c_loop and CSQP_SOURCE.is_file():
            sources.append(CSQP_SOURCE)  # the loop in C too
        large = sum(f.stat().st_size for f in sources) > LARGE_SOURCE
        text = inline_min_max(sources[0].read_text())
        if lanes and not large:
            text = replace_bodies(text, lanes)
        sources[0].write_text(text)
        src = b"".join(f.read_bytes() for f in sources)
        flags = (*(CFLAGS_LARGE if large else CFLAGS), f"-DMJNMPC_MAXN={c_maxn(n)}")
        version = ca.__version__  # type: ignore[attr-defined]  # casadi's stubs omit it
        key = hashlib.sha256(
            src
            + " ".join(flags).encode()
            + version.encode()
            + cpu_model().encode()
            + compiler_version(cc).encode()
        ).hexdigest()[:20]
        lib = cache_dir() / f"nmpc_{key}.so"
        cache_hit = lib.is_file()
        if not cache_hit:
            with entry_lock(lib):  # one compile per key, however many processes want it
                cache_hit = lib.is_file()  # made by another process while this one waited
                if not cache_hit and not _compile(cc, flags, sources, lib, Path(tmp, "lib.so")):
                    return None
    return Library(lib, cache_hit, len(sources) > 1)


def run_compiler(
    cc: str, flags: Sequence[str], out: Path, inputs: Sequence[str | Path]
) -> tuple[subprocess.CompletedProcess, list[str]]:
    """``cc flags -o out inputs -lm``, and again without `OPTIONAL_FLAGS` if that fails with
    them (a compiler that does not know one: the same library, a little slower): the last run
    and the flags it had. Ours (`compile_library`) and the benchmark's peer compile by it."""

    def run(fl: list[str]) -> subprocess.CompletedProcess:
        cmd = [cc, *fl, "-o", str(out), *map(str, inputs), "-lm"]
        return subprocess.run(cmd, capture_output=True, text=True)

    used = list(flags)
    p = run(used)
    plain = [f for f in used if f not in OPTIONAL_FLAGS]
    if p.returncode != 0 and len(plain) < len(used):
        used = plain
        p = run(used)
    return p, used


def _compile(cc: str, flags: Sequence[str], sources: list[Path], lib: Path, out: Path) -> bool:
    """Compile ``sources`` to ``out`` (`run_compiler`) and move it to ``lib`` atomically
    (False, with a warning, if the compiler fails)."""
    p, _ = run_compiler(cc, flags, out, sources)
    if p.returncode != 0:
        first = (p.stderr.strip().splitlines() or ["?"])[0]
        warnings.warn(
            f"compiling the NMPC failed ({first}); running in CasADi's VM",
            RuntimeWarning,
            stacklevel=5,
        )
        return False
    install_library(out, lib)
    return True


def install_library(out: Path, lib: Path) -> None:
    """Put the compiled ``out`` at ``lib`` in the cache atomically (a copy beside it, renamed):
    a process loading ``lib`` never sees a partial file."""
    fd, part = tempfile.mkstemp(dir=lib.parent, suffix=".so.part")
    os.close(fd)
    shutil.copyfile(out, part)
    os.chmod(part, 0o755)
    os.replace(part, lib)
