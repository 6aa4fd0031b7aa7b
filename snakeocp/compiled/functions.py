"""One CasADi Function (and its Jacobian) compiled into a cached shared library."""

from __future__ import annotations

import os
import time
from pathlib import Path

import casadi as ca

from ._common import REPORTS, CompileReport, c_source, cached_library, enabled, fallback

__all__ = ["compile_function", "compile_library"]


def compile_function(f: ca.Function, *, with_jacobian: bool = True,
                     folder: str | os.PathLike | None = None,
                     identity: str | None = None) -> ca.Function:
    """A compiled copy of ``f`` from the disk cache (built on first use), or ``f``.

    Args:
        f: a CasADi Function (SX or MX; it must be code-generatable).
        with_jacobian: also compile ``f.jacobian()`` into the same library, so that
            solvers that differentiate ``f`` (IDAS, IPOPT) run compiled code too.
        folder: cache folder (default :func:`cache_dir`).
        identity: what determines ``f`` when the caller knows it, for the cache key
            in place of ``f.serialize()`` (5 ms for the complex model's actuator
            function): e.g. :meth:`snakeocp.models.Model.graph_identity` for a
            Function derived from a stored model graph. It must change whenever
            ``f`` could; None: the serialised graph.

    Returns:
        An external Function with the same name, inputs and outputs as ``f``; or
        ``f`` itself when compilation is off or impossible (one
        :class:`CompileNotice` per process says why).
    """
    if not enabled():
        return f
    t0 = time.perf_counter()
    # the serialised graph identifies the Function (and is far cheaper to make
    # than its C source, which is generated only when the entry is built)
    key = f.serialize() if identity is None else f"given: {identity}"
    lib, action = cached_library(f.name(), key, lambda: c_source(f, with_jacobian),
                                  {"jacobian": with_jacobian}, folder)
    if lib is None:
        return f
    try:
        out = ca.external(f.name(), str(lib))
    except RuntimeError as err:
        return fallback(f, f"loading {lib.name} failed: {err}", t0)
    REPORTS.append(CompileReport(f.name(), action, time.perf_counter() - t0, str(lib)))
    return out


def compile_library(name: str, identity: str, write_source, *,
                    folder: str | os.PathLike | None = None) -> Path | None:
    """A shared library built from C that ``write_source`` writes, cached on disk.

    For code that is not one Function, e.g. the functions an NLP solver needs
    (``solver.generate_dependencies``, which ``casadi.nlpsol(name, plugin,
    library)`` loads back). The entry is keyed, locked and checksummed as in
    :func:`compile_function`.

    Args:
        name: the entry's name (file name prefix).
        identity: a string that determines the source (e.g. a serialised
            Function and the options it is built with); the cache key hashes it.
        write_source: ``write_source(path)`` writes the C source into ``path``
            (a ``.c`` file name); called only when the entry is built.
        folder: cache folder (default :func:`cache_dir`).

    Returns:
        The library's path, or None when compilation is off or impossible (one
        :class:`CompileNotice` per process says why).
    """
    if not enabled():
        return None

    def source() -> str:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="snakeocp-source-") as tmp:
            path = Path(tmp) / f"{name}.c"
            write_source(str(path))
            return path.read_text()

    t0 = time.perf_counter()
    lib, action = cached_library(name, identity, source, {"library": True}, folder)
    if lib is not None:
        REPORTS.append(CompileReport(name, action, time.perf_counter() - t0, str(lib)))
    return lib
