"""The box QP solved by OSQP's own embedded C code (``OSQP.codegen``), built once, called from compiled code.

:class:`~nhh_pin.control.qp.BoxLeastSquares` calls OSQP through its Python API, whose call overhead
(~30 us) dominates a haptic cycle that saturates. OSQP can instead generate its solver as C code
for one problem structure (``OSQP.codegen(parameters="matrices")``: ``P``, ``q`` and the bounds
change at every call, the sparsity patterns and the settings are fixed). This module

* generates that code for the box problem of ``BoxLeastSquares`` with ``n`` variables (a dense upper
  triangular ``P``, ``A = I``) with the same OSQP settings, and compiles it with a small C wrapper
  (:data:`WRAPPER_C`: one call that updates the data, solves and copies the solution out) into a
  shared library, in a cache directory keyed by OSQP's version, ``n``, the settings and the wrapper
  (:func:`build_library`; the set-up runs it through the job ``nhh-build-solver``, ``scripts/build_solver.py``);
* loads it for every :class:`EmbeddedBoxQP`, which is a ``BoxLeastSquares`` with the same
  interface and results. The generated solver keeps its workspace in C globals: each instance
  loads **its own copy** of the library, so no two solvers share a workspace or a warm start;
* calls it from compiled code (:func:`embedded_solve`: the C functions' addresses, called through an LLVM
  intrinsic; by ctypes under ``NUMBA_DISABLE_JIT=1``), which the haptic loop's fused cycle calls too
  (:mod:`~nhh_pin.control.fused`).

The generated code has no polishing (OSQP's embedded mode leaves it out): its solutions are those of
the Python OSQP with the same settings and ``polishing=False`` (the tests compare them to 1e-9). A
solved problem is then polished by :func:`~nhh_pin.control.exact_qp.polish_box_qp` (compiled: the
exact optimum of OSQP's active set, kept only if it meets the KKT conditions), as OSQP's own
polishing would (``polish=False`` leaves OSQP's solution as it is).

Without a C compiler (or when the build fails) :func:`box_qp` returns the Python
``BoxLeastSquares`` and says so once (a :class:`SolverFallbackWarning`). The generated files are
not part of the project: they are rebuilt from the installed OSQP, the same sources and settings
giving the same library (timestamps aside).

Units: whatever the caller's problem has (the renderer's is in N m).
"""

from __future__ import annotations

import _ctypes
import ctypes
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
import weakref
from pathlib import Path
from typing import Any

import numba
import numpy as np
import osqp
import scipy.sparse as sp
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ..errors import InputError, NhhError
from .exact_qp import polish_box_qp, stage_box_qp
from .qp import _STATUS, BoxLeastSquares, QPResult, as_float_array

__all__ = ["EmbeddedBoxQP", "SolverBuildError", "SolverFallbackWarning", "box_qp", "build_library", "cache_dir",
           "clear_build_failures", "embedded_solve"]

#: The C wrapper compiled with the generated code: update the data, solve, copy the solution out.
WRAPPER_C = r"""
#include "osqp.h"
#define NHH_EXPORT __attribute__((visibility("default")))
extern OSQPSolver PREFIXsolver;
#define S (&PREFIXsolver)

/* q, l, u (n each) then Px (n(n+1)/2, the upper triangle column by column) updated, solved; the
   solution into x (n), the iterations into *iter. Returns OSQP's status value, or -1 (the vectors
   refused: l > u), -2 (the matrix refused), -3 (the solve failed). */
NHH_EXPORT int nhh_update_and_solve(const double* Px, const double* q, const double* l, const double* u,
                                    double* x, int* iter) {
    OSQPInt m, n, k;
    if (osqp_update_data_vec(S, q, l, u)) return -1;
    if (osqp_update_data_mat(S, Px, OSQP_NULL, 0, OSQP_NULL, OSQP_NULL, 0)) return -2;
    if (osqp_solve(S)) return -3;
    osqp_get_dimensions(S, &m, &n);
    for (k = 0; k < n; k++) x[k] = S->solution->x[k];
    *iter = (int)S->info->iter;
    return (int)S->info->status_val;
}

/* the iterates at zero (the next solve starts cold) */
NHH_EXPORT void nhh_cold_start(void) { osqp_cold_start(S); }

/* n, m, sizeof(OSQPFloat), sizeof(OSQPInt), OSQP_EMBEDDED_MODE */
NHH_EXPORT void nhh_dims(int* out) {
    OSQPInt m, n;
    osqp_get_dimensions(S, &m, &n);
    out[0] = (int)n; out[1] = (int)m; out[2] = (int)sizeof(OSQPFloat); out[3] = (int)sizeof(OSQPInt);
    out[4] = OSQP_EMBEDDED_MODE;
}
"""
_PREFIX = "nhh_box_"
_LIBRARY = "libnhh_box_qp.so"


#: OSQP's status value of a solved problem (what ``nhh_update_and_solve`` returns for it).
SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
#: :func:`embedded_solve`'s code for data it refused before the C code saw it (wrong sizes are the caller's check).
REFUSED = -10


@intrinsic
def _solve_intrinsic(typingctx: Any, fn: Any, px: Any, q: Any, lb: Any, ub: Any, x: Any, it: Any) -> Any:  # noqa: ARG001
    """``nhh_update_and_solve`` at the address ``fn`` on the six addresses: its int result (compiled code only)."""
    sig = types.int32(types.intp, types.intp, types.intp, types.intp, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:  # noqa: ARG001
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), [vp] * 6).as_pointer())
        return builder.call(f, [builder.inttoptr(a, vp) for a in args[1:]])
    return sig, codegen


@intrinsic
def _cold_intrinsic(typingctx: Any, fn: Any) -> Any:  # noqa: ARG001
    """The C function ``void f(void)`` at the address ``fn`` (compiled code only)."""
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:  # noqa: ARG001
        builder.call(builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), []).as_pointer()), [])
        return context.get_dummy_value()
    return types.void(types.intp), codegen


def _solve_by_ctypes(fn: int, px: int, q: int, lb: int, ub: int, x: int, it: int) -> int:
    """:func:`_solve_intrinsic` from Python (what runs under ``NUMBA_DISABLE_JIT=1``, as mutation testing does)."""
    return int(ctypes.CFUNCTYPE(ctypes.c_int, *[ctypes.c_void_p] * 6)(fn)(px, q, lb, ub, x, it))


def _cold_by_ctypes(fn: int) -> None:
    """:func:`_cold_intrinsic` from Python."""
    ctypes.CFUNCTYPE(None)(fn)()


_JIT_DISABLED = bool(getattr(numba.config, "DISABLE_JIT", 0))
_call_solve: Any = _solve_by_ctypes if _JIT_DISABLED else _solve_intrinsic
_call_void: Any = _cold_by_ctypes if _JIT_DISABLED else _cold_intrinsic


def embedded_solve(solve_fn: int, cold_fn: int, data: np.ndarray, x: np.ndarray, it: np.ndarray, Px: np.ndarray,
                   q: np.ndarray, lb: np.ndarray, ub: np.ndarray, polish: bool) -> tuple[int, bool]:
    """One solve of the generated solver at ``solve_fn`` (``cold_fn`` its cold start): ``(code, polished)``.

    The data copied into the C code's buffer ``data`` and checked (:func:`~nhh_pin.control.exact_qp.stage_box_qp`:
    :data:`REFUSED` if not finite or ``lb > ub``), solved into ``x`` (n,) and ``it`` (1,) int32;
    ``code`` is OSQP's status value (:data:`SOLVED`), or negative when the C code refused the data or
    failed. A solve that does not succeed (or whose solution is not finite) starts the next one
    cold; a solved one is polished in place when ``polish``
    (:func:`~nhh_pin.control.exact_qp.polish_box_qp`). The sizes are the caller's to check.
    """
    m, n = Px.size, q.size
    if not stage_box_qp(Px, q, lb, ub, data):
        _call_void(cold_fn)
        return REFUSED, False
    d, step = data.ctypes.data, data.itemsize
    code = _call_solve(solve_fn, d, d + m * step, d + (m + n) * step, d + (m + 2 * n) * step, x.ctypes.data,
                       it.ctypes.data)
    finite = True
    for i in range(n):
        if not np.isfinite(x[i]):
            finite = False
    if code != SOLVED or not finite:
        _call_void(cold_fn)
        return code, False
    if not polish:
        return code, False
    return code, polish_box_qp(data[:m], data[m:m + n], data[m + n:m + 2 * n], data[m + 2 * n:], x)


_ra = types.Array(types.float64, 1, "A", readonly=True)
_w = types.Array(types.float64, 1, "C")
# Compiled with an explicit signature (a writable or strided array taken as well: no call compiles a new variant)
embedded_solve = numba.njit(types.Tuple((types.intp, types.boolean))(
    types.intp, types.intp, _w, _w, types.Array(types.int32, 1, "C"), _ra, _ra, _ra, _ra, types.boolean),
    cache=True, nogil=True, error_model="numpy")(embedded_solve)


class SolverBuildError(NhhError):
    """The embedded OSQP solver could not be generated, compiled or loaded (the message says which step)."""


class SolverFallbackWarning(UserWarning):
    """The embedded OSQP solver is not available: the Python OSQP is used instead (same problem, slower).

    A ``UserWarning``, not a ``RuntimeWarning``: a program that turns runtime warnings into errors still
    gets its renderer (on the Python OSQP).
    """


#: Builds that failed in this process, by cache key, with the reason: not retried, warned about once
#: (the one per-process memo of this module; :func:`clear_build_failures`, or ``nhh_pin.clear_caches()``,
#: forgets them, e.g. after installing a compiler).
_FAILURES: dict[str, str] = {}
_FAILURES_LOCK = threading.Lock()


def clear_build_failures() -> None:
    """Forget the builds that failed (the next :func:`box_qp` tries again, and warns again if it fails)."""
    with _FAILURES_LOCK:
        _FAILURES.clear()


def cache_dir() -> Path:
    """The build cache: ``$NHH_PIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/nhh_pin``, else ``~/.cache/nhh_pin``."""
    env = os.environ.get("NHH_PIN_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nhh_pin"


def _settings(eps: float, max_iter: int) -> dict:
    """The OSQP settings of :class:`~nhh_pin.control.qp.BoxLeastSquares` (polishing: embedded has none)."""
    return dict(verbose=False, warm_starting=True, polishing=False, eps_abs=float(eps), eps_rel=float(eps),
                max_iter=int(max_iter), check_termination=5)


def _python_solver(n: int, settings: dict) -> osqp.OSQP:
    solver = osqp.OSQP(algebra="builtin")  # codegen needs the built-in linear algebra
    solver.setup(P=sp.csc_matrix(np.triu(np.ones((n, n)))), q=np.zeros(n), A=sp.eye(n, format="csc"),
                 l=-np.ones(n), u=np.ones(n), **settings)
    return solver


def _compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        exe = shutil.which(name) if name else None
        if exe:
            return exe
    raise SolverBuildError("no C compiler found ($CC, cc, gcc, clang on the PATH): the embedded OSQP solver "
                           "cannot be built")


_CODEGEN = dict(parameters="matrices", use_float=False, printing_enable=False, profiling_enable=False,
                interrupt_enable=False, include_codegen_src=True)
_CFLAGS = ("-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-std=c99")


def _key(n: int, settings: dict, cc: str) -> str:
    """The cache key: what the library's bytes depend on.

    OSQP's version, the problem, the settings, the code generation, the wrapper, the compiler and its
    flags, the machine.
    """
    blob = json.dumps(dict(osqp=osqp.__version__, n=n, settings=settings, codegen=_CODEGEN, wrapper=WRAPPER_C,
                           prefix=_PREFIX, cc=cc, cflags=_CFLAGS, platform=sys.platform,
                           machine=platform.machine()), sort_keys=True)
    return f"osqp-{osqp.__version__}-n{n}-" + hashlib.sha256(blob.encode()).hexdigest()[:16]


def _check_n(n: object) -> int:
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= int(n) <= 64):
        raise InputError(f"n: expected the number of variables, an integer in [1, 64], got {n!r}")
    return int(n)


def build_library(n: int = 4, eps: float = 1e-9, max_iter: int = 4000, directory: Path | None = None) -> Path:
    """The shared library of the embedded solver for ``n`` variables, built if it is not in the cache yet.

    Generates the code (``OSQP.codegen``, ``parameters="matrices"``, double precision, no printing,
    profiling or interrupts) into a scratch folder of ``directory`` (default :func:`cache_dir`), compiles
    it with the wrapper (``cc -O2 -fPIC -shared -fvisibility=hidden``), records the library's SHA-256
    and publishes the folder atomically under its key (after an ``fsync``). Scratch folders left by a
    build that was killed are removed after an hour. Returns the library's path.

    Raises
    ------
    InputError
        ``n``, ``eps`` or ``max_iter`` out of range.
    SolverBuildError
        No C compiler, the cache cannot be written, or the generation or the compilation failed (with
        the compiler's message).
    """
    n = _check_n(n)
    if not (isinstance(eps, (int, float)) and 0.0 < float(eps) < 1.0):
        raise InputError(f"eps: expected a tolerance in (0, 1), got {eps!r}")
    if not (isinstance(max_iter, (int, np.integer)) and not isinstance(max_iter, bool) and int(max_iter) >= 1):
        raise InputError(f"max_iter: expected a positive iteration limit, got {max_iter!r}")
    settings = _settings(eps, max_iter)
    root = Path(directory) if directory is not None else cache_dir()
    cc = _compiler()
    final = root / _key(n, settings, cc)
    try:
        if (final / _LIBRARY).is_file():
            return final / _LIBRARY
        root.mkdir(parents=True, exist_ok=True)
        for old in root.glob(".build-*"):  # left by a build that was killed
            if time.time() - old.stat().st_mtime > 3600:
                shutil.rmtree(old, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=root))
    except OSError as exc:
        raise SolverBuildError(f"cannot use the solver cache {root}: {exc}") from exc
    try:
        _generate_and_compile(n, settings, cc, tmp)
        try:
            os.rename(tmp, final)
        except OSError:  # another process published the same key first
            if not (final / _LIBRARY).is_file():
                raise SolverBuildError(f"cannot publish the built solver to {final}") from None
    except OSError as exc:
        raise SolverBuildError(f"building the embedded OSQP solver in {tmp} failed: {exc}") from exc
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final / _LIBRARY


def _generate_and_compile(n: int, settings: dict, cc: str, tmp: Path) -> None:
    """OSQP's code and the wrapper, compiled into ``tmp`` with ``build.json`` (its SHA-256), synced to disk."""
    gen = tmp / "gen"
    try:
        _python_solver(n, settings).codegen(str(gen), prefix=_PREFIX, extension_name=None, force_rewrite=True,
                                            compile=False, **_CODEGEN)
    except Exception as exc:  # OSQP's generator: any failure is a build failure
        raise SolverBuildError(f"OSQP {osqp.__version__} could not generate the solver: {exc}") from exc
    (gen / "nhh_wrapper.c").write_text(WRAPPER_C.replace("PREFIX", _PREFIX))
    sources = sorted(f"src/{p.name}" for p in (gen / "src").glob("*.c"))
    cmd = [cc, *_CFLAGS, "-Iinc/public", "-Iinc/private", "-I.", *sources, f"{_PREFIX}workspace.c", "nhh_wrapper.c",
           "-o", f"../{_LIBRARY}", "-lm"]
    try:
        run = subprocess.run(cmd, cwd=gen, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.SubprocessError) as exc:
        raise SolverBuildError(f"the C compiler {cc} could not run: {exc}") from exc
    if run.returncode != 0:
        raise SolverBuildError(f"compiling the embedded OSQP solver failed ({cc} exit {run.returncode}): "
                               f"{run.stderr.strip()[-2000:] or 'no message'}")
    data = (tmp / _LIBRARY).read_bytes()
    (tmp / "build.json").write_text(json.dumps(dict(osqp=osqp.__version__, n=n, settings=settings, command=cmd,
                                                    sha256=hashlib.sha256(data).hexdigest()), indent=1))
    for f in (tmp / _LIBRARY, tmp / "build.json", tmp):
        fd = os.open(f, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; the cache may be shared


def _load_private_copy(library: Path) -> tuple[ctypes.CDLL, int]:
    """The library, checked against its recorded SHA-256, loaded from an anonymous in-memory copy of its own.

    Its C globals (the solver's workspace) belong to the caller; nothing is written to the cache (it may
    be read-only or another user's). Returns the library and the descriptor of its copy, which must stay
    open while it is loaded (:func:`_unload`): ``dlopen`` knows a library by its path, and
    ``/proc/self/fd/N`` names another copy once ``N`` is reused. Raises :class:`SolverBuildError` if
    the bytes are not the ones built.
    """
    data = library.read_bytes()
    try:
        want = json.loads((library.parent / "build.json").read_text())["sha256"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SolverBuildError(f"{library}: its build record is missing or unreadable ({exc})") from exc
    if hashlib.sha256(data).hexdigest() != want:
        raise SolverBuildError(f"{library} is not the library that was built (its SHA-256 differs): delete "
                               f"{library.parent} to rebuild it")
    fd = os.memfd_create("nhh_box_qp", 0)
    try:
        os.write(fd, data)
        return ctypes.CDLL(f"/proc/self/fd/{fd}"), fd
    except BaseException:
        os.close(fd)
        raise


def _unload(handle: int, fd: int) -> None:
    """Unmap a library of :func:`_load_private_copy`, then close its copy."""
    try:
        _ctypes.dlclose(handle)
    finally:
        os.close(fd)


class EmbeddedBoxQP(BoxLeastSquares):
    """:class:`~nhh_pin.control.qp.BoxLeastSquares` solved by OSQP's generated C code (module docstring).

    The same problem, settings and interface (:meth:`solve`, :meth:`solve_normal`, :meth:`reset`,
    ``resets``); OSQP's polishing replaced by :func:`~nhh_pin.control.exact_qp.polish_box_qp`. Each
    instance has its own workspace and warm start.

    Parameters
    ----------
    n : int
        Number of variables (1 ... 64).
    eps, max_iter : float, int
        OSQP's tolerances and iteration limit (fixed in the generated code).
    directory : Path, optional
        The build cache (default :func:`cache_dir`).
    polish : bool
        Polish solved problems (:func:`~nhh_pin.control.exact_qp.polish_box_qp`; ``polished`` counts them).

    Raises
    ------
    SolverBuildError
        The solver could not be built or loaded (:func:`box_qp` falls back instead).
    """

    def __init__(self, n: int = 4, eps: float = 1e-9, max_iter: int = 4000, directory: Path | None = None,
                 polish: bool = True) -> None:
        library = build_library(n, eps, max_iter, directory)
        try:
            lib, fd = _load_private_copy(library)
        except OSError as exc:
            raise SolverBuildError(f"the embedded OSQP solver {library} could not be loaded: {exc}") from exc
        weakref.finalize(self, _unload, lib._handle, fd)  # unmapped with the solver
        try:
            solve = lib.nhh_update_and_solve
            cold = lib.nhh_cold_start
            dims_fn = lib.nhh_dims
        except AttributeError as exc:
            raise SolverBuildError(f"the embedded OSQP solver {library} could not be loaded: {exc}") from exc
        cold.argtypes, cold.restype = [], None
        dims = np.zeros(5, dtype=np.int32)
        dims_fn(ctypes.c_void_p(dims.ctypes.data))
        self.n = _check_n(n)
        if dims.tolist() != [self.n, self.n, 8, dims[3], 2] or dims[3] not in (4, 8):
            raise SolverBuildError(f"the embedded OSQP solver {library} is not the problem asked for: dims "
                                   f"{dims.tolist()} (n, m, float size, int size, embedded mode)")
        self.library = library
        self._lib, self._cold = lib, cold  # (the library kept loaded while the addresses are in use)
        #: the addresses of the C functions (what compiled code calls: :func:`embedded_solve`)
        self.solve_address = int(ctypes.cast(solve, ctypes.c_void_p).value or 0)
        self.cold_address = int(ctypes.cast(cold, ctypes.c_void_p).value or 0)
        n = self.n
        nnz = n * (n + 1) // 2
        #: the data (Px, q, lb, ub), the solution and the iteration count, where the C code reads and writes them
        self._data = np.zeros(nnz + 3 * n)
        self._x = np.zeros(n)
        self._iter = np.zeros(1, dtype=np.int32)
        self._shapes = ((nnz,), (n,))
        #: what :func:`embedded_solve` takes after the addresses: the data buffer, the solution, the iterations
        self.buffers = (self._data, self._x, self._iter)
        self.polish = bool(polish)
        self.polished = 0
        order = np.array([[i, j] for j in range(n) for i in range(j + 1)])
        self._rows, self._cols = order[:, 0], order[:, 1]
        self.resets = 0
        # compile (or load the cache of) the solve and the polish now, not in the first saturated cycle: on data
        # the solve refuses (the C code's workspace stays as generated, the iterates at zero, so that its first
        # solve is a fresh Python OSQP's) and on a problem of its own
        embedded_solve(self.solve_address, self.cold_address, self._data, self._x, self._iter, np.zeros(nnz),
                       np.zeros(n), np.ones(n), -np.ones(n), False)
        polish_box_qp(np.eye(n)[self._rows, self._cols], np.ones(n), -np.ones(n), np.ones(n), np.zeros(n))

    def solve_normal(self, Px: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> QPResult:
        """``min x^T P x / 2 + q^T x`` within ``[lb, ub]`` (as :meth:`BoxLeastSquares.solve_normal`).

        Data of the wrong size, not finite, or refused by OSQP (``lb > ub``): ``"failed"``, and the
        warm start is forgotten, as after every solve that does not succeed (:func:`embedded_solve`).
        """
        Px, q, lb, ub = (as_float_array(a) for a in (Px, q, lb, ub))
        tri, vec = self._shapes
        if Px.shape != tri or q.shape != vec or lb.shape != vec or ub.shape != vec:
            return self._failed()
        code, polished = embedded_solve(self.solve_address, self.cold_address, self._data, self._x, self._iter,
                                        Px, q, lb, ub, self.polish)
        return self.outcome(code, polished)

    def outcome(self, code: int, polished: bool) -> QPResult:
        """The :class:`~nhh_pin.control.qp.QPResult` of :func:`embedded_solve`'s ``(code, polished)``, counted.

        A solve that started the next one cold counts in ``resets``, a polished one in ``polished``.
        """
        x = self._x.copy()
        if code != SOLVED or not np.isfinite(x).all():
            self.resets += 1
        self.polished += bool(polished)
        if code < 0:
            return QPResult(np.full(self.n, np.nan), "failed", 0)
        return QPResult(x, _STATUS.get(code, "failed"), int(self._iter[0]))

    def _failed(self) -> QPResult:
        self.reset()
        return QPResult(np.full(self.n, np.nan), "failed", 0)

    def reset(self) -> None:
        """Forget the warm start (the iterates at zero)."""
        self.resets += 1
        self._cold()


def box_qp(n: int = 4, eps: float = 1e-9, max_iter: int = 4000) -> BoxLeastSquares:
    """The fastest box QP available: :class:`EmbeddedBoxQP`, else the Python OSQP (and a warning, once).

    A build that failed is remembered (:data:`_FAILURES`, :func:`clear_build_failures`): it is not retried
    for the next renderer, and the :class:`SolverFallbackWarning` is issued the first time only.
    ``NHH_PIN_EMBEDDED_OSQP=0`` in the environment chooses the Python OSQP without a warning.
    """
    if os.environ.get("NHH_PIN_EMBEDDED_OSQP", "1") != "0":
        key = f"{cache_dir()}|{n}|{eps!r}|{max_iter!r}"
        with _FAILURES_LOCK:
            failed = key in _FAILURES
        if not failed:
            try:
                return EmbeddedBoxQP(n, eps, max_iter)
            except SolverBuildError as exc:
                with _FAILURES_LOCK:
                    first = key not in _FAILURES
                    _FAILURES[key] = str(exc)
                if first:
                    warnings.warn(f"the embedded OSQP solver is not available ({exc}); the Python OSQP is used "
                                  "(same problem, ~30 us more per solve)", SolverFallbackWarning, stacklevel=2)
    return BoxLeastSquares(n, eps=eps, max_iter=max_iter)
