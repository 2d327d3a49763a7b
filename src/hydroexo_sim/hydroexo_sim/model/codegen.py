"""Compile CasADi functions to C (the hot 1 kHz kernels), with the CasADi VM as the reference.

``compiled(f)`` generates C for ``f`` with CasADi's code generator, compiles it with the system C
compiler into a cache folder keyed by the SHA-256 of the generated source, and returns the loaded
function (``casadi.external``), which computes the same expression graph. If anything fails — no
compiler, a read-only cache — it warns once and returns ``f`` itself, so results never depend on
whether compilation worked (tests check that both agree). ``HYDROEXO_CODEGEN=0`` disables it.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import numpy.typing as npt

__all__ = ["compiled", "cache_dir", "codegen_enabled", "BufferedFunction", "NumpyFunction", "SX_OPTIONS", "flattened"]

#: options of the compiled per-sample kernels (the laws, the plant step and its sensors, the fused
#: period; not the ExoModel functions): common subexpressions (e.g. the sines of q that the mass
#: matrix, the contact pose and the cylinder geometry each take) are computed once. Results equal
#: to rounding: over 5 s of each of six Set1/3/4 runs, one valve command sample in 5000 of FARC+C3
#: moved by 2e-14 (relative), every other series bitwise equal; a run near chaos can amplify such
#: a last digit (one of 160 short campaign runs: 3.4 % in its tracking RMS).
SX_OPTIONS = {"cse": True}


def flattened(f: ca.Function) -> ca.Function:
    """``f`` (MX calling SX functions) expanded into one SX graph with :data:`SX_OPTIONS`: no
    calls between its parts, and common subexpressions computed once across them."""
    flat = f.expand()
    return ca.Function(f.name(), flat.sx_in(), flat.call(flat.sx_in()), f.name_in(), f.name_out(), SX_OPTIONS)

_LOADED: dict[str, ca.Function] = {}


def codegen_enabled() -> bool:
    return os.environ.get("HYDROEXO_CODEGEN", "1") not in ("0", "false", "no") and shutil.which("gcc") is not None


def cache_dir() -> Path:
    """``$HYDROEXO_CACHE_DIR``, else ``$XDG_CACHE_HOME/hydroexo``, else ``~/.cache/hydroexo``."""
    env = os.environ.get("HYDROEXO_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hydroexo"


def compiled(f: ca.Function) -> ca.Function:
    """The C-compiled equivalent of ``f`` (cached), or ``f`` if compilation is not possible."""
    if not codegen_enabled():
        return f
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})  # the name prefixes symbols: fixed
            cg.add(f)
            cg.generate(tmp + os.sep)
            src_path = Path(tmp) / f"{f.name()}.c"
            source = src_path.read_bytes()
            digest = hashlib.sha256(source + ca.__version__.encode()).hexdigest()[:16]
            if digest in _LOADED:
                return _LOADED[digest]
            out_dir = cache_dir()
            out_dir.mkdir(parents=True, exist_ok=True)
            so = out_dir / f"{f.name()}_{digest}.so"
            if not so.is_file():
                partial = so.with_suffix(f".{os.getpid()}.tmp")
                subprocess.run(["gcc", "-O2", "-shared", "-fPIC", str(src_path), "-o", str(partial), "-lm"],
                               check=True, capture_output=True, timeout=300)
                os.replace(partial, so)  # atomic: concurrent processes never load half a library
        g = ca.external(f.name(), str(so))
        _LOADED[digest] = g
        return g
    except Exception as exc:  # noqa: BLE001 - any failure: fall back to the (identical) VM
        warnings.warn(f"hydroexo: could not compile {f.name()} to C ({exc}); using the CasADi VM", RuntimeWarning,
                      stacklevel=2)
        return f


class BufferedFunction:
    """Call a one-input, one-output CasADi function on numpy arrays without conversions.

    CasADi's Python call converts numpy to DM and back (≈ 20 µs for 150 numbers, ten times the
    compiled kernel itself); ``Function.buffer()`` evaluates directly in two bound numpy arrays.
    ``__call__(x)`` returns a fresh copy of the output, so callers may keep it.
    """

    def __init__(self, f: ca.Function):
        if f.n_in() != 1 or f.n_out() != 1:
            raise ValueError(f"{f.name()}: BufferedFunction needs one dense input and one dense output")
        self.function = f
        self.x = np.zeros(f.nnz_in(0))
        self.y = np.zeros(f.nnz_out(0))
        self._buf, self._eval = f.buffer()
        self._buf.set_arg(0, self.x.data)
        self._buf.set_res(0, self.y.data)

    def __call__(self, x: npt.ArrayLike) -> np.ndarray:
        np.copyto(self.x, x)
        self._eval()
        return self.y.copy()


class NumpyFunction:
    """Call any CasADi function on numpy arrays through bound buffers (no DM conversion).

    Inputs are copied into preallocated arrays, the function is evaluated in place, and each output
    comes back as a fresh numpy array: shape (n,) for a column, (rows, cols) for a matrix (CasADi
    stores column-major). Sparse outputs are densified once, at construction. One instance keeps
    one workspace: it is not thread-safe (every hydroexo node is single-threaded).
    """

    def __init__(self, f: ca.Function):
        ins = [ca.SX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
        outs = f.call(ins)
        self.function = ca.Function(f.name(), ins, [ca.densify(o) for o in outs])
        self._in = [np.zeros(f.numel_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.numel_out(i)) for i in range(f.n_out())]
        self._shape = [(f.size1_out(i),) if f.size2_out(i) == 1 else (f.size1_out(i), f.size2_out(i))
                       for i in range(f.n_out())]
        self._all_columns = all(len(s) == 1 for s in self._shape)
        self._buf, self._eval = self.function.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, a.data)
        for i, a in enumerate(self._out):
            self._buf.set_res(i, a.data)

    def __call__(self, *args: npt.ArrayLike) -> list[np.ndarray]:
        if len(args) != len(self._in):
            raise ValueError(f"{self.function.name()}: expected {len(self._in)} arguments, got {len(args)}")
        for dst, x in zip(self._in, args):
            # a 1-D array is its own column-major ravel: assigned directly (the common case per sample)
            dst[:] = x if type(x) is np.ndarray and x.ndim == 1 else np.ravel(x, order="F")
        self._eval()
        if self._all_columns:
            return [y.copy() for y in self._out]
        return [y.reshape(s, order="F").copy() if len(s) == 2 else y.copy() for y, s in zip(self._out, self._shape)]
