"""Build a bundle's C solver with the system compiler and call it through ctypes.

:func:`build_library` compiles the generated ``softik_ik.c`` into a shared library in a
cache folder: ``$SOFTIK_CACHE_DIR``, else ``$XDG_CACHE_HOME/softik/csolver``, else
``~/.cache/softik/csolver``. The file is named after the sha256 of the generated source (which
names the bundle's own sha256), the compiler and its flags, so a bundle is compiled once and a
changed bundle gets a new library. Builds happen in a private temporary folder inside the cache
and the finished library is moved into place with ``os.replace``: concurrent builds of the same
bundle each produce the same file and the last rename wins, and a reader never sees a
half-written library. Nothing outside the cache folder is written.

The compiler is ``$CC`` (split like a shell command line), else the first of ``cc``, ``gcc``,
``clang`` on the ``PATH``. Without one, :class:`~pipeline.errors.CSolverError` says so in one
line.

:class:`CSolver` wraps the library: :meth:`CSolver.solve_batch` passes numpy arrays by pointer
(float64, C order). The ctypes signatures are set once at load; arguments go as ``c_void_p``
addresses, so a call with preallocated arrays does no conversion.

numpy and the standard library only (ctypes, subprocess).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np

from pipeline.errors import CSolverError
from pipeline.runtime.ccode.generate import HEADER, SOURCE, CSource

__all__ = ["CFLAGS", "CSolver", "build_library", "cache_dir", "find_compiler"]

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
"""Flags of the shared library build (the warning flags are the tests' business)."""


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` or the first of cc, gcc, clang on the PATH.

    Raises:
        CSolverError: No compiler found.
    """
    env = os.environ.get("CC", "").strip()
    if env:
        argv = shlex.split(env)
        if shutil.which(argv[0]):
            return argv
        raise CSolverError(f"$CC is {env!r}, which is not on the PATH; set CC to a C compiler")
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return [found]
    raise CSolverError(
        "no C compiler found (looked for $CC, cc, gcc, clang) for backend='c'; install one "
        "(apt-get install gcc) or load the bundle with the default backend='numpy'"
    )


def cache_dir() -> Path:
    """Where compiled solvers are kept (see the module docstring)."""
    env = os.environ.get("SOFTIK_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "softik" / "csolver"


def build_library(src: CSource, *, real: str = "double", extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile a generated solver into a shared library (cached; see the module docstring).

    Args:
        src: From :func:`~pipeline.runtime.ccode.generate.c_solver_source`.
        real: ``"double"`` or ``"float"`` (``-DSOFTIK_REAL=float``).
        extra_flags: More compiler flags (e.g. warnings as errors).

    Returns:
        The path of the library.

    Raises:
        CSolverError: No compiler, an unwritable cache folder, or a failed compile.
    """
    if real not in ("double", "float"):
        raise CSolverError(f"real must be 'double' or 'float', got {real!r}")
    cc = find_compiler()
    flags = [*CFLAGS, *extra_flags] + (["-DSOFTIK_REAL=float"] if real == "float" else [])
    key = hashlib.sha256(
        "\0".join([src.header, src.source, *cc, *flags]).encode("utf-8")
    ).hexdigest()[:24]
    folder = cache_dir()
    lib = folder / f"softik_ik-{key}.so"
    if lib.is_file():
        return lib
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        work = Path(tempfile.mkdtemp(prefix=".build-", dir=folder))
    except OSError as e:
        raise CSolverError(
            f"cannot write the C solver cache {folder} ({e.strerror}); set SOFTIK_CACHE_DIR "
            "to a writable folder"
        ) from e
    try:
        (work / HEADER).write_text(src.header, encoding="utf-8")
        (work / SOURCE).write_text(src.source, encoding="utf-8")
        out = work / lib.name
        cmd = [*cc, *flags, "-o", str(out), str(work / SOURCE), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["no message"])[0]
            raise CSolverError(f"compiling the C solver failed ({shlex.join(cmd)}): {first}")
        os.replace(out, lib)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return lib


def _ptr(a: np.ndarray | None) -> int | None:
    return None if a is None else a.ctypes.data


class CSolver:
    """A loaded C solver of one bundle.

    Args:
        path: The shared library from :func:`build_library`.
        n_motors: P.  n_shape: N (the library must have been generated for the same bundle).
        real: The library's ``softik_real``: ``"double"`` or ``"float"``.
    """

    def __init__(
        self, path: str | os.PathLike[str], n_motors: int, n_shape: int, real: str = "double"
    ) -> None:
        try:
            self.lib = ctypes.CDLL(str(path))
        except OSError as e:
            raise CSolverError(f"cannot load the C solver {path}: {e}") from e
        vp = ctypes.c_void_p
        self.solve = self.lib.softik_ik_solve
        self.solve.argtypes = [vp, vp, vp, vp, vp]
        self.solve.restype = ctypes.c_int
        self.predict = self.lib.softik_ik_predict
        self.predict.argtypes = [vp, vp]
        self.predict.restype = None
        self.batch = self.lib.softik_ik_solve_batch
        self.batch.argtypes = [ctypes.c_long, vp, vp, vp, vp, vp, vp, vp]
        self.batch.restype = ctypes.c_long
        self.n_motors, self.n_shape = int(n_motors), int(n_shape)
        self.n_markers = self.n_shape // 3
        self.dtype = np.float32 if real == "float" else np.float64
        self._local = threading.local()

    def solve_one(
        self, goal: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray, float, int, np.ndarray, int]:
        """Solve one goal into this thread's preallocated arrays (the latency path).

        Args:
            goal: Goal shape [m], shape (N,), float64 (the library's real type).
            weights: Weights, shape (N,), or None for all ones.

        Returns:
            alpha (P,) [steps], objective [m²], region, residual per marker (M,) [mm] and the
            C return code. alpha and the residuals are views of the thread's buffers,
            overwritten by its next call: copy them to keep them.
        """
        buf = getattr(self._local, "buf", None)
        if buf is None:
            arrays = (
                np.empty(self.n_motors, dtype=self.dtype),
                np.empty(1, dtype=self.dtype),
                np.empty(1, dtype=np.intc),
                np.empty(self.n_markers, dtype=self.dtype),
                np.empty(1, dtype=np.intc),
            )
            buf = self._local.buf = (arrays, [a.ctypes.data for a in arrays])
        (alpha, obj, region, res, code), ptrs = buf
        g = np.ascontiguousarray(goal, dtype=self.dtype)
        w = None if weights is None else np.ascontiguousarray(weights, dtype=self.dtype)
        if g.shape != (self.n_shape,) or (w is not None and w.shape != g.shape):
            raise CSolverError(f"goal and weights must have shape ({self.n_shape},)")
        self.batch(1, g.ctypes.data, _ptr(w), *ptrs)
        return alpha, float(obj[0]), int(region[0]), res, int(code[0])

    @classmethod
    def for_source(cls, src: CSource, real: str = "double") -> CSolver:
        """Build (or find in the cache) and load the library of a generated source."""
        return cls(build_library(src, real=real), src.n_motors, src.n_shape, real)

    def solve_batch(
        self, goals: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Solve B goals.

        Args:
            goals: Goal shapes [m], shape (B, N); NaN entries are left out.
            weights: Weights, shape (B, N), or None for all ones.

        Returns:
            alpha (B, P) [steps], objective (B,) [m²], region (B,), residual per marker
            (B, M) [mm] and the C return code per goal (B,); reals of the library's type
            (float32 for a float build). A goal with a negative code keeps NaN outputs and
            region -1.
        """
        g = np.ascontiguousarray(goals, dtype=self.dtype)
        w = None if weights is None else np.ascontiguousarray(weights, dtype=self.dtype)
        if g.ndim != 2 or g.shape[1] != self.n_shape or (w is not None and w.shape != g.shape):
            raise CSolverError(f"goals and weights must have shape (B, {self.n_shape})")
        b = g.shape[0]
        alpha = np.full((b, self.n_motors), np.nan, dtype=self.dtype)  # rows of bad goals stay
        obj = np.full(b, np.nan, dtype=self.dtype)  # NaN and region -1: C writes nothing there
        region = np.full(b, -1, dtype=np.intc)
        res = np.full((b, self.n_markers), np.nan, dtype=self.dtype)
        codes = np.empty(b, dtype=np.intc)
        self.batch(
            b, _ptr(g), _ptr(w), _ptr(alpha), _ptr(obj), _ptr(region), _ptr(res), _ptr(codes)
        )
        return alpha, obj, region.astype(np.int64), res, codes
