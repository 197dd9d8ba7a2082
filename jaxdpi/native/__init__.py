"""Native (C++) CPU kernels, built on first use and registered as XLA FFI targets.

Two kernels live here (``pair_kernel.cc``), both fused contact laws with their segment
sums in one pass: the pair law, an exact re-statement of
:func:`jaxdpi.dem.interactions._pair_terms`, and the wall law of
:func:`jaxdpi.dem.interactions._wall_law_xla` (the walls' distances and normals stay in
JAX). XLA's CPU backend re-evaluates a contact law once per output array (it makes no
multi-output fusions, ``benchmarks/PROFILE_NOTES.md``); the native kernels evaluate it
once per slot.

Building needs a C++17 compiler (``$CXX``, else ``c++``/``g++``) and the XLA FFI headers
that ship with jaxlib (``jax.ffi.include_dir()``). The shared library is cached under
``$JAXDPI_CACHE_DIR`` (default ``~/.cache/jaxdpi``), keyed by the source, the jaxlib
version, the compiler flags and the CPU's features, so it is built once per machine. No compiler: :func:`available` is False and
the callers keep the pure-JAX path (``DEMConfig.pair_kernel = "auto"``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import jax

_SOURCE = Path(__file__).with_name("pair_kernel.cc")
PAIR_TARGET = "jaxdpi_pair_forces"
WALL_TARGET = "jaxdpi_wall_forces"
# -ffp-contract=off: no FMAs, so the arithmetic rounds as XLA's does, operation by
# operation; -O3 without -ffast-math keeps IEEE semantics (vector sqrt and division are
# correctly rounded too). -march=native: the pair loop vectorises (gathers, AVX2/AVX-512)
# as XLA's own CPU code does; the library is therefore keyed by this machine's CPU.
_FLAGS = (
    "-O3", "-march=native", "-std=c++17", "-shared", "-fPIC", "-ffp-contract=off",
    "-fno-math-errno",
)  # fmt: skip
_lock = threading.Lock()
_state: dict = {}


class NativeBuildError(RuntimeError):
    """The native kernels could not be compiled or loaded."""


def _compiler() -> str | None:
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cache_dir() -> Path:
    root = os.environ.get("JAXDPI_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "jaxdpi"
    )
    return Path(root)


def _cpu_signature() -> bytes:
    """What -march=native depends on: the CPU's model and feature flags (Linux), else the
    architecture name; a cache shared between unlike machines then keeps one build each."""
    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features"))]
        return "".join(sorted(set(lines))).encode()
    except OSError:
        return (platform.machine() + platform.processor()).encode()


def _library_path() -> Path:
    import jaxlib

    text = _SOURCE.read_bytes() + jaxlib.__version__.encode() + " ".join(_FLAGS).encode()
    text += _cpu_signature()
    key = hashlib.sha256(text).hexdigest()[:16]
    return _cache_dir() / f"pair_kernel.{key}.so"


def build() -> Path:
    """Compile ``pair_kernel.cc`` into the cache (atomically) and return the library path.

    Raises:
        NativeBuildError: no compiler, or the compiler failed (its output in the message).
    """
    lib = _library_path()
    if lib.exists():
        return lib
    cxx = _compiler()
    if cxx is None:
        raise NativeBuildError("no C++ compiler found (set $CXX, or install g++)")
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
    os.close(fd)
    cmd = [cxx, *_FLAGS, "-I", jax.ffi.include_dir(), str(_SOURCE), "-o", tmp]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        os.unlink(tmp)
        raise NativeBuildError(f"{' '.join(cmd)} failed:\n{done.stderr[-4000:]}")
    os.replace(tmp, lib)  # another process may have built it meanwhile: same bytes
    return lib


def ensure_registered() -> None:
    """Build (if needed), load and register the native targets with XLA, once.

    Raises:
        NativeBuildError: see :func:`build`.
    """
    with _lock:
        if _state.get("registered"):
            return
        if "error" in _state:
            raise _state["error"]
        try:
            library = ctypes.cdll.LoadLibrary(str(build()))
            for target, symbol in (
                (PAIR_TARGET, library.JaxdpiPairForces),
                (WALL_TARGET, library.JaxdpiWallForces),
            ):
                jax.ffi.register_ffi_target(target, jax.ffi.pycapsule(symbol), platform="cpu")
        except (NativeBuildError, OSError) as err:
            _state["error"] = (
                err if isinstance(err, NativeBuildError) else NativeBuildError(str(err))
            )
            raise _state["error"] from err
        _state["library"] = library  # keep it loaded
        _state["registered"] = True


def available() -> bool:
    """True when the native kernels are (or can be) built and registered here."""
    try:
        ensure_registered()
    except (NativeBuildError, AttributeError, ImportError):  # no jax.ffi: an older JAX
        return False
    return True
