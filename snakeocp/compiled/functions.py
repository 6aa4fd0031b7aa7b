"""One CasADi Function (and its Jacobian) compiled into a cached shared library."""

from __future__ import annotations

import os
import time
from pathlib import Path

import casadi as ca

from ._common import (REPORTS, CompileReport, c_source, cache_dir, cached_library, enabled,
                      fallback, sha256, write_record)

__all__ = ["compile_function", "compile_library"]


def compile_function(f, *, with_jacobian: bool = True,
                     folder: str | os.PathLike | None = None,
                     known_as: str | None = None, name: str | None = None) -> ca.Function:
    """A compiled copy of ``f`` from the disk cache (built on first use), or ``f``.

    Args:
        f: a CasADi Function (SX or MX; it must be code-generatable), or, with
            ``known_as`` and ``name``, a callable of no arguments that returns it,
            called only when the library or the record of its key has to be made
            or compiled code cannot run (a warm process then neither builds nor
            deserialises ``f``).
        with_jacobian: also compile ``f.jacobian()`` into the same library, so that
            solvers that differentiate ``f`` (IDAS, IPOPT) run compiled code too.
        folder: cache folder (default :func:`cache_dir`).
        known_as: a string that determines ``f`` (it must change whenever ``f``
            could), e.g. :func:`snakeocp.models._store.graph_identity` for a
            Function derived from a stored model graph. The digest of ``f``'s
            serialisation, the entry's key, is then kept in the cache under it
            (``NAME-K.serial``), so later processes do not serialise ``f`` (5 ms
            for the complex model's actuator function); the key itself stays the
            digest of the graph, so a new package version reuses the library.
            None: ``f`` is serialised for its key.
        name: ``f``'s name, needed (and only taken) when ``f`` is a callable.

    Returns:
        An external Function with the same name, inputs and outputs as ``f``; or
        ``f`` itself when compilation is off or impossible (one
        :class:`CompileNotice` per process says why).
    """
    made: list = []

    def function() -> ca.Function:
        if not made:
            made.append(f() if deferred else f)
            if deferred and made[0].name() != name:
                raise ValueError(f"compile_function: the Function made is named "
                                 f"{made[0].name()!r}, not {name!r}")
        return made[0]

    deferred = not isinstance(f, ca.Function)
    if deferred and (known_as is None or name is None or not callable(f)):
        raise TypeError("compile_function: f must be a casadi Function, or a callable "
                        "that makes one together with known_as and name")
    if not enabled():
        return function()
    name = name if deferred else f.name()
    t0 = time.perf_counter()
    folder = Path(folder) if folder is not None else cache_dir()
    # the serialised graph identifies the Function (and is far cheaper to make
    # than its C source, which is generated only when the entry is built)
    key = (function().serialize() if known_as is None else
           f"serialised, sha256 {_serial_digest(function, name, known_as, folder)}")
    lib, action = cached_library(name, key, lambda: c_source(function(), with_jacobian),
                                  {"jacobian": with_jacobian}, folder)
    if lib is None:
        return function()
    try:
        out = ca.external(name, str(lib))
    except RuntimeError as err:
        return fallback(function(), f"loading {lib.name} failed: {err}", t0)
    REPORTS.append(CompileReport(name, action, time.perf_counter() - t0, str(lib)))
    return out


def _serial_digest(function, name: str, known_as: str, folder: Path) -> str:
    """SHA-256 of ``function().serialize()``, kept in ``folder`` under ``known_as``
    (a file that is missing, unreadable or not a digest is made again)."""
    tag = sha256(known_as.encode()).hexdigest()[:32]
    path = folder / f"{name}-{tag}.serial"
    try:
        digest = path.read_text().strip()
        if len(digest) == 64 and all(c in "0123456789abcdef" for c in digest):
            return digest
    except (OSError, UnicodeDecodeError):
        pass
    digest = sha256(function().serialize().encode()).hexdigest()
    write_record(path, digest + "\n")      # a read-only cache: serialised again next time
    return digest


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
