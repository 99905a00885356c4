"""The native CPU kernel for the reservoir's ELL matvec: C++ behind an XLA FFI custom call.

XLA:CPU lowers the pure-JAX gather (:func:`esl_mjx.models.reservoir.ell_matvec`'s ``"gather"``
backend) to a loop with per-element index arithmetic, and SciPy (``"host"``) pays a Python
callback on every step. ``ell_kernel.cc`` does the same product inside the compiled program:
one state is a plain indexed loop; a batch is transposed in blocks of 16 states, so each
stored entry costs one contiguous load and one FMA per 16 states (docs/benchmarks.md).

The library is compiled on first use with the system C++ compiler (``$CXX``, else ``c++``)
against jaxlib's FFI headers, for this CPU (``-march=native``), into a cache directory
(``$ESL_MJX_CACHE``, else ``~/.cache/esl_mjx``) keyed by the source, the flags, jaxlib's
version and the CPU, written atomically so concurrent first uses are safe. Where no compiler
works, :func:`available` is False (with one :class:`NativeKernelWarning` saying why) and
``ESL_MATVEC=auto`` keeps the other kernels.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import jaxlib

from esl_mjx.errors import NativeKernelUnavailableError

__all__ = ["NativeKernelWarning", "available", "library_path", "ell_matvec_native"]

_TARGET = "esl_ell_matvec"
_SOURCE = Path(__file__).with_name("ell_kernel.cc")
_FLAGS = ("-O3", "-march=native", "-std=c++17", "-shared", "-fPIC", "-fopenmp-simd")
_state: dict = {}  # "path" once built, "error" once failed, "registered"


class NativeKernelWarning(UserWarning):
    """The native ELL kernel could not be built here; the JAX gather / SciPy kernels are used."""


def _cpu_id() -> str:
    try:  # the model and flags decide what -march=native emits
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        return "\n".join(sorted({ln for ln in lines if ln.startswith(("model name", "flags"))}))
    except OSError:
        return platform.processor()


def _cache_dir() -> Path:
    root = os.environ.get("ESL_MJX_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "esl_mjx")
    return Path(root)


def _build() -> Path:
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if not cxx:
        raise RuntimeError("no C++ compiler found (set CXX)")
    key = hashlib.sha256("\0".join([_SOURCE.read_text(), *_FLAGS, cxx, jaxlib.__version__, _cpu_id()])
                         .encode()).hexdigest()[:16]
    path = _cache_dir() / f"ell_kernel-{key}.so"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=path.parent)
    os.close(fd)
    try:
        cmd = [cxx, *_FLAGS, "-I", jax.ffi.include_dir(), str(_SOURCE), "-o", tmp]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr.strip()[-2000:]}")
        os.replace(tmp, path)  # atomic: a concurrent build or reader never sees half a library
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def library_path() -> Path:
    """Builds (once per cache) and registers the kernel; returns the shared library's path.

    Raises :class:`NativeKernelUnavailableError` with the compiler's message when it cannot be built.
    """
    if "error" in _state:
        raise NativeKernelUnavailableError(_state["error"])
    if "registered" not in _state:
        try:
            path = _build()
            lib = ctypes.CDLL(str(path))
            jax.ffi.register_ffi_target(_TARGET, jax.ffi.pycapsule(lib.EslEllMatvec), platform="cpu")
        except (OSError, RuntimeError, subprocess.SubprocessError) as e:
            _state["error"] = f"native ELL kernel unavailable: {e}"
            raise NativeKernelUnavailableError(_state["error"]) from e
        _state.update(path=path, lib=lib, registered=True)
    return _state["path"]


def available() -> bool:
    """Whether the kernel is built and registered (tries once; warns once if it cannot)."""
    try:
        library_path()
        return True
    except NativeKernelUnavailableError as e:
        if not _state.get("warned"):
            _state["warned"] = True
            warnings.warn(str(e), NativeKernelWarning, stacklevel=2)
        return False


def ell_matvec_native(x: jax.Array, idx: jax.Array, val: jax.Array) -> jax.Array:
    """``out[..., i] = sum_j val[i, j] x[..., idx[i, j]]``: x (..., N) float32, idx/val (N, k).

    CPU only; vmaps over the state and over the matrix (``expand_dims``: the kernel
    broadcasts size-1 group axes). No VJP of its own: :func:`esl_mjx.models.reservoir.ell_matvec`
    differentiates through the transposed matrix.
    """
    library_path()
    call = jax.ffi.ffi_call(_TARGET, jax.ShapeDtypeStruct(x.shape, jnp.float32), vmap_method="expand_dims")
    return call(x, idx.astype(jnp.int32), val)
