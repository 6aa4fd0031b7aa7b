"""An explicit Runge-Kutta integrator in C, compiled with an ODE's generated C.

:func:`ode_integrator` writes the C of an explicit ODE ``xdot = f(t, x, p)``
(CasADi's code generator) and of a small adaptive integrator that calls it
directly, compiles both into one shared library kept in the disk cache (keyed,
locked and checksummed as every entry of :mod:`snakeocp.compiled`) and loads it
with ``ctypes``. No CasADi runtime runs inside the integration: no virtual
machine, no timers around each call, no linear algebra.

The method is DOP853 (Dormand and Prince's pair of orders 8 and 5(3), Hairer's
error estimator and step size control, coefficients in
:mod:`snakeocp.compiled.dop853_tableau`, its C in :mod:`snakeocp.compiled.dop853_c`):

* a step is accepted when the scaled error norm ``err`` is at most 1, with
  ``sc_i = atol + rtol * max(|x_i|, |x_new_i|)`` and
  ``err = h ||e5||^2 / sqrt(n (||e5||^2 + 0.01 ||e3||^2))`` (norms of the
  two estimators divided by ``sc``);
* the next step is ``h * min(6, max(1/3, 0.9 err^(-1/8)))``, not larger than
  the last after a rejection; the first step is Hairer's estimate from
  ``f(t0, x0)`` and one Euler step;
* every output time is a step end (the step before it is shortened, or the
  last two share the gap): no sample is interpolated. DOP853's 7th-order dense
  output was tried and left out: the PD closed loops run at the method's
  stability limit (joint error poles near -45.6 1/s), where the interpolant
  misses the stiff joint velocities. On Fig. 5 (control-oriented, rtol = atol =
  1e-5) the samples between step ends were off by up to 5.9e-4 (scipy's DOP853
  with ``t_eval``: 5.6e-4) while the step ends were within 1e-6; stepping onto
  the 0.05 s grid costs 7-30 % more evaluations of ``f`` there;
* a NaN or inf from ``f`` rejects the step and shrinks it tenfold; when the step
  size collapses after one, the run stops with ``RHSFUNC_FAIL`` (a blown-up
  state or coefficient), otherwise with ``ERR_FAIL``; more than ``max_steps``
  steps between two output times stop it with ``TOO_MUCH_WORK`` (the words of
  :mod:`snakeocp.simulate` for CVODES's codes of the same names).

The C integrates in calls of at most :data:`EVALUATIONS_PER_CALL` evaluations
of ``f`` and returns to Python between them, so Ctrl-C stops a long run within
a fraction of a second; the samples reached are kept.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ._common import (REPORTS, CompileReport, cache_dir, cached_library, compiler, enabled,
                      sha256, write_record)
from .dop853_c import BETA, DRIVER, library_source, stages_source

if TYPE_CHECKING:                       # ctypes is imported when first used (start-up)
    import ctypes

__all__ = ["EVALUATIONS_PER_CALL", "NativeIntegrator", "NativeSolverUnavailable",
           "ode_integrator"]

#: evaluations of ``f`` per call into C (about 0.05 s for the complex model)
EVALUATIONS_PER_CALL = 40000

#: the driver's return codes and the words of the failure codes
_CODES = {2: "TOO_MUCH_WORK", 3: "ERR_FAIL", 4: "RHSFUNC_FAIL", 5: "out of memory"}


class NativeSolverUnavailable(ValueError):
    """The compiled integrator cannot run here (compilation off, no compiler, or
    the build failed); the message says why and what to use instead."""


#: loaded libraries by path, the library of each ODE Function asked for, and of each
#: ``(name, known_as, cache folder, compiler)`` with the ODE's sizes
_LIBRARIES: dict[str, ctypes.CDLL] = {}
_BY_FUNCTION: dict[int, tuple] = {}
_BY_KNOWN: dict[tuple, tuple] = {}


def _library(name: str, f: ca.Function) -> ctypes.CDLL:
    """The compiled library of ``f`` with the integrator, from the cache (built when
    missing), loaded once per process."""
    hit = _BY_FUNCTION.get(id(f))
    if hit is not None and hit[0] is f:
        return hit[1]
    lib = _load(name, f.serialize(), lambda: library_source(f))
    if len(_BY_FUNCTION) >= 32:
        _BY_FUNCTION.clear()
    _BY_FUNCTION[id(f)] = (f, lib)
    return lib


def _known_library(name: str, make, known_as: str) -> tuple:
    """``(library, n_x, n_p)`` of the ODE ``make()`` builds, named ``known_as``; not
    built when its record (``NAME_dop853-TAG.serial``: digest, sizes) and library are."""
    folder = cache_dir()
    where = (name, known_as, str(folder), compiler())    # a process may change either
    hit = _BY_KNOWN.get(where)
    if hit is not None:
        return hit
    tag = sha256(known_as.encode()).hexdigest()[:32]
    record = folder / f"{name}_dop853-{tag}.serial"
    built: list = []

    def ode() -> ca.Function:
        if not built:
            built.append(_checked(make()))
        return built[0]

    try:
        digest, n_x, n_p = record.read_text().split()
        sizes = (int(n_x), int(n_p))
        if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise ValueError(digest)
    except (OSError, UnicodeDecodeError, ValueError):
        f = ode()
        digest, sizes = sha256(f.serialize().encode()).hexdigest(), \
            (f.nnz_in(1), f.nnz_in(2))
        write_record(record, f"{digest} {sizes[0]} {sizes[1]}\n")
    lib = _load(name, f"serialised, sha256 {digest}", lambda: library_source(ode()))
    _BY_KNOWN[where] = (lib, *sizes)
    return _BY_KNOWN[where]


def _load(name: str, key: str, source) -> ctypes.CDLL:
    """The library of the ODE whose identity ends in ``key`` (its serialisation or its
    digest), from the cache or built from ``source()``; loaded once per process."""
    t0 = time.perf_counter()
    identity = f"dop853\n{BETA}\n{DRIVER}\n{stages_source()}\n{key}"
    n_reports = len(REPORTS)
    path, action = cached_library(f"{name}_dop853", identity, source,
                                  {"integrator": name, "solver": "dop853"}, None)
    if path is None:
        reasons = [r.reason for r in REPORTS[n_reports:] if r.reason]
        raise NativeSolverUnavailable(
            "solver 'dop853' runs compiled C and its library could not be built"
            + (f" ({reasons[-1]})" if reasons else "") + "; use solver 'idas' or 'cvodes'")
    lib_path = str(path)
    if lib_path not in _LIBRARIES:
        import ctypes

        lib = ctypes.CDLL(lib_path)
        dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        lib.snake_dop853.argtypes = [dp, dp, dp, dp, ctypes.c_int, dp, dp, ctypes.c_double,
                                     ctypes.c_double, ctypes.c_longlong, ctypes.c_longlong,
                                     ctypes.POINTER(ctypes.c_longlong), ip]
        lib.snake_dop853.restype = ctypes.c_int
        _LIBRARIES[lib_path] = lib
    REPORTS.append(CompileReport(f"{name}_dop853", action, time.perf_counter() - t0,
                                 lib_path))
    return _LIBRARIES[lib_path]


def _unavailable() -> str:
    """Why the compiled integrator cannot run here, or ``""``."""
    if not enabled():
        return ("solver 'dop853' runs compiled C, and compilation is switched off "
                "(--no-compile or SNAKEOCP_NO_COMPILE=1); use solver 'idas' or 'cvodes'")
    if compiler() is None:
        return ("solver 'dop853' runs compiled C, and no C compiler was found (install gcc "
                "or set SNAKEOCP_CC); use solver 'idas' or 'cvodes'")
    return ""


class NativeIntegrator:
    """The compiled DOP853 integrator of one ODE on one output grid.

    Built by :func:`ode_integrator`; :meth:`run` integrates from ``t = 0``.

    Args:
        lib: the loaded library (from :func:`ode_integrator`).
        n_x: number of states.
        n_p: number of parameters.
        grid: output times, increasing, in (0, t_end]; the last is the end.
        rtol, atol: relative and absolute tolerances of the error test.
        max_steps: most steps between two output times.
    """

    def __init__(self, lib: ctypes.CDLL, n_x: int, n_p: int, grid, rtol: float, atol: float,
                 max_steps: int):
        self.lib, self.n_x, self.n_p = lib, int(n_x), int(n_p)
        self.grid = np.ascontiguousarray(grid, dtype=float)
        self.rtol, self.atol, self.max_steps = float(rtol), float(atol), int(max_steps)

    def run(self, x0, p) -> tuple[np.ndarray, RuntimeError | None, dict]:
        """Integrate from ``x0`` at ``t = 0`` with parameters ``p``.

        Args:
            x0: initial state (``n_x``).
            p: the ODE's parameter vector.

        Returns:
            ``(xs, error, stats)``: the states at the output times reached, shape
            ``(r, n_x)`` (``r = len(grid)`` on success); None or a RuntimeError
            whose text holds the failure code (``TOO_MUCH_WORK``, ``ERR_FAIL``,
            ``RHSFUNC_FAIL``) or ``interrupted`` (Ctrl-C between two calls into
            C); ``n_steps``, ``n_accepted``, ``n_rejected``, ``n_fev``.
        """
        import ctypes

        dp = ctypes.POINTER(ctypes.c_double)
        n_out = self.grid.size
        x = np.array(x0, dtype=float).ravel()
        par = np.ascontiguousarray(p, dtype=float).ravel()
        if x.size != self.n_x or par.size != self.n_p:   # the C reads exactly these
            raise ValueError(f"x0 must have {self.n_x} entries and p {self.n_p}, got "
                             f"{x.size} and {par.size}")
        xs = np.full((n_out, self.n_x), np.nan)
        t, h = ctypes.c_double(0.0), ctypes.c_double(0.0)
        counters = (ctypes.c_longlong * 5)()
        reached, done, code = ctypes.c_int(0), 0, 1
        error = None
        try:
            while code == 1 and done < n_out:
                code = self.lib.snake_dop853(
                    ctypes.byref(t), x.ctypes.data_as(dp), ctypes.byref(h),
                    par.ctypes.data_as(dp), n_out - done,
                    self.grid[done:].ctypes.data_as(dp), xs[done:].ctypes.data_as(dp),
                    self.rtol, self.atol, self.max_steps, EVALUATIONS_PER_CALL, counters,
                    ctypes.byref(reached))
                done += reached.value
        except KeyboardInterrupt:
            # the rows written are finite, the rest still NaN (the interrupt may
            # come between the call's return and the count above)
            finite = np.all(np.isfinite(xs), axis=1)
            done = n_out if finite.all() else int(np.argmin(finite))
            error = RuntimeError("dop853 interrupted")
        if error is None and code > 1:
            error = RuntimeError(f"dop853 failed at t = {t.value:.6g}: {_CODES[code]}")
        stats = dict(zip(("n_steps", "n_accepted", "n_rejected", "n_fev"), list(counters)[:4]))
        return xs[:done], error, stats


def ode_integrator(name: str, f, grid, rtol: float, atol: float, max_steps: int, *,
                   known_as: str | None = None) -> NativeIntegrator:
    """The compiled DOP853 integrator of ``xdot = f(t, x, p)`` on ``grid``.

    The library (``f``'s generated C and the integrator) is built on the first
    request and kept in the disk cache; every grid and tolerance of ``f`` shares
    it. There is no fallback: where it cannot be built, it raises.

    Args:
        name: the cache entry's name (the library is ``NAME_dop853-KEY.so``).
        f: a CasADi Function of ``(t, x, p)`` (scalar, column, column) with one
            output, ``xdot`` (same size as ``x``), or a callable of no arguments
            that returns it (with ``known_as``, called only when the library or
            its record has to be made).
        grid: output times, strictly increasing, in (0, t_end]; the run ends at
            the last.
        rtol, atol: tolerances of the error test.
        max_steps: most steps between two output times.
        known_as: a string that determines ``f`` (it must change whenever ``f``
            could; :func:`snakeocp.models._store.graph_identity` for an ODE
            derived from a stored model graph). The digest of ``f``'s
            serialisation and its sizes are kept in the cache under it, so later
            processes neither build nor serialise ``f``; the library's key is
            still the digest of the graph. None: ``f`` is serialised for its key.

    Raises:
        NativeSolverUnavailable: compilation is off, no C compiler was found or
            the build failed (a ValueError: the message says which and what to
            use instead).
    """
    why = _unavailable()        # asked first, on every call: compilation may be switched
    if why:                     # off since, and nothing is built where it cannot run
        raise NativeSolverUnavailable(why)
    make = (lambda: f) if isinstance(f, ca.Function) or not callable(f) else f
    if known_as is not None:
        lib, n_x, n_p = _known_library(name, make, known_as)
        return NativeIntegrator(lib, n_x, n_p, grid, rtol, atol, max_steps)
    f = _checked(make())
    return NativeIntegrator(_library(name, f), f.nnz_in(1), f.nnz_in(2), grid, rtol, atol,
                            max_steps)


def _checked(f) -> ca.Function:
    """``f`` if it is a Function of ``(t, x, p)`` returning ``xdot``, else a ValueError."""
    if (not isinstance(f, ca.Function) or f.n_in() != 3 or f.n_out() != 1
            or f.nnz_out(0) != f.nnz_in(1) or f.nnz_in(0) != 1):
        raise ValueError(f"f must be a Function of (t, x, p) returning xdot, got {f}")
    return f
