"""Compiled CasADi Functions and integrators with a per-user disk cache.

Four kinds of entries, all keyed by what built them and checked before use:

* :func:`integrator`: a ``casadi.integrator`` built on its DAE and the DAE's
  Jacobian compiled into a shared library (``NAME_dae-KEY.so``, one per DAE,
  whatever the grid or tolerances); it gives the virtual machine's results bit
  for bit;
* :func:`compile_function`: one Function (and its Jacobian) as a shared library
  (``NAME-KEY.so``), used for outputs evaluated along a trajectory; given
  ``known_as``, the digest of the Function's serialisation (its key) is kept in
  ``NAME-K.serial``, so a later process does not serialise it again;
* :func:`ode_integrator`: an explicit ODE's C and an adaptive Runge-Kutta
  integrator (DOP853) in C that calls it, one library (``NAME_dop853-KEY.so``)
  loaded with ``ctypes``; no CasADi runtime in the integration, and no fallback
  (:mod:`snakeocp.compiled.native`);
* :func:`load_or_build`: symbolic graphs (a model's Functions) serialised
  (``NAME-KEY.graph``: one line of JSON, then the serialisations with their
  CRC-32s, of which a reader reads, checks and decodes only those it uses), so a
  process does not rebuild them.

:func:`compile_function` turns a CasADi Function (and, by default, its
Jacobian, which IDAS and the NLP solvers ask for) into C, compiles it once into
a shared library and keeps the library in a cache folder. A later process with
the same Function loads the library in milliseconds instead of paying the
compiler again.

Cache key: a SHA-256 hash of the serialised Function (which holds the whole
expression graph, its names and sparsity), the CasADi version, the compiler
(its path, the file it resolves to, its size and time), the flags and the CPU
architecture. An entry
is two files, ``NAME-KEY.so`` and ``NAME-KEY.json``; the JSON, written last,
records the library's own SHA-256, so a damaged or half-written library is
never loaded: it is rebuilt. Builders of the same entry (sweep workers, Dask
workers) take a file lock on ``NAME-KEY.lock``; the loser of the race waits and
then loads the winner's library. Every file is written to a temporary name in
the cache folder and renamed into place.

Where no C compiler is found, the build fails, or compilation is switched off
(``SNAKEOCP_NO_COMPILE=1``, :func:`set_enabled`, the commands' ``--no-compile``),
the Function is returned as it is and evaluated by CasADi's virtual machine:
the results are the same to rounding, only slower. One notice says so per
process.

Environment: ``SNAKEOCP_COMPILE_EAGER`` (compile integrators on first use),
``SNAKEOCP_CACHE_DIR`` (default ``$XDG_CACHE_HOME/snakeocp/compiled``
or ``~/.cache/snakeocp/compiled``), ``SNAKEOCP_NO_COMPILE``, ``SNAKEOCP_CC``
(compiler, default ``gcc`` or ``cc``), ``SNAKEOCP_CFLAGS`` (default ``-O1``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ._common import (REPORTS, CompileNotice, CompileReport, cache_dir, compiler, enabled,
                      entry_ok, set_enabled)
from .functions import compile_function, compile_library
from .graphs import graph_digest, load_or_build, package_fingerprint
from .integrators import integrator
from .native import NativeIntegrator, NativeSolverUnavailable, ode_integrator

__all__ = ["CompileNotice", "CompileReport", "REPORTS", "cache_dir", "cache_info", "clear_cache",
           "compile_function", "compile_library", "compiler", "enabled", "graph_digest",
           "integrator", "load_or_build", "NativeIntegrator", "NativeSolverUnavailable",
           "ode_integrator",
           "package_fingerprint", "set_enabled"]


def cache_info(folder: str | os.PathLike | None = None) -> dict:
    """What the cache holds.

    Args:
        folder: cache folder (default :func:`cache_dir`).

    Returns:
        ``{"folder", "entries", "graphs", "bytes", "compiler", "enabled", "functions"}``
        (``graphs``: stored symbolic graphs, see :func:`load_or_build`), where
        ``functions`` lists ``{"function", "kind", "created", "bytes", "valid"}`` per
        entry (``kind``: a compiled ``"function"`` or an ``"integrator"``'s DAE).
    """
    folder = Path(folder) if folder is not None else cache_dir()
    rows, total = [], 0
    for meta in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            rec = json.loads(meta.read_text())
        except (OSError, ValueError):
            rec = {}
        lib = meta.with_suffix(".so")
        size = lib.stat().st_size if lib.is_file() else 0
        total += size
        rows.append({"function": rec.get("function", rec.get("integrator", meta.stem)),
                     "kind": "integrator" if "integrator" in rec else "function",
                     "created": rec.get("created"), "bytes": size,
                     "valid": entry_ok(lib, meta, rec.get("key", ""))})
    graphs = sorted(folder.glob("*.graph")) if folder.is_dir() else []
    total += sum(g.stat().st_size for g in graphs)
    return {"folder": str(folder), "entries": len(rows), "graphs": len(graphs), "bytes": total,
            "compiler": compiler(), "enabled": enabled(), "functions": rows}


#: the suffixes of the files of a cache entry
_ENTRY_SUFFIXES = (".so", ".json", ".lock", ".graph", ".casadi", ".seen", ".c", ".serial")


def _is_entry(path: Path) -> bool:
    """Whether ``path`` is a file of a cache entry: ``NAME-<32 hex digits>.<suffix>``
    (so that a cache folder set to a folder in use keeps the user's own files)."""
    stem = path.stem
    return (path.suffix in _ENTRY_SUFFIXES and len(stem) > 33 and stem[-33] == "-"
            and all(c in "0123456789abcdef" for c in stem[-32:]) and path.is_file())


def clear_cache(folder: str | os.PathLike | None = None) -> int:
    """Delete every cache entry (and nothing else); returns the number of files removed.

    Args:
        folder: cache folder (default :func:`cache_dir`).
    """
    folder = Path(folder) if folder is not None else cache_dir()
    n = 0
    if folder.is_dir():
        for path in folder.iterdir():
            if _is_entry(path):
                path.unlink()
                n += 1
    return n
