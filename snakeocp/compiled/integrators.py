"""CasADi integrators on a compiled DAE kept in the disk cache."""

from __future__ import annotations

import json
import time

import casadi as ca

from ._common import (REPORTS, CompileReport, cache_dir, cached_library, compiler, eager,
                      enabled, fallback_notice, sha256, write_record)

__all__ = ["integrator"]


def integrator(name: str, solver: str, dae, t0: float, grid, opts: dict, *,
               known_as: str | None = None) -> ca.Function:
    """``casadi.integrator`` whose DAE is compiled C, kept on disk and shared.

    The DAE (a Function of ``t, x, z, p, u``) and the Jacobian blocks the solver
    asks for are generated as C and compiled once into a shared library
    (``NAME_dae-KEY.so``), keyed by the DAE's serialised graph and the solver,
    not by the output grid or the tolerances: one library serves every
    integrator of that DAE. The integrator is then built by CasADi on the
    library's functions (``casadi.external``), which takes milliseconds. The
    Jacobian blocks are the very expressions the solver would derive from the
    DAE itself, so the results are those of the virtual machine bit for bit.

    Compiling takes seconds, so it is done on the *second* request of an
    integrator (model, grid, options; a ``NAME-KEY.seen`` marker records the
    first): one-off grids never pay for it. ``SNAKEOCP_COMPILE_EAGER=1``
    compiles on the first request. Where compilation is off or impossible, the
    plain ``casadi.integrator`` is returned.

    Args:
        name, solver, t0, grid, opts: as for ``casadi.integrator``.
        dae: the DAE as a dict of SX expressions (keys of ``casadi.dyn_in()`` and
            ``casadi.dyn_out()``); with ``known_as``, also a callable of no
            arguments that returns it (called only when it is needed: the library
            or its record missing, the first request, a fallback).
        known_as: a string that determines the DAE (it must change whenever the
            DAE could; :func:`snakeocp.models._store.graph_identity` for one derived
            from a stored model graph): the digest of its serialisation is kept in
            the cache under it (``NAME_dae-TAG.serial``), so a later process whose
            library is whole neither builds nor serialises the DAE. None: the DAE
            is serialised for the key.
    """
    t_start = time.perf_counter()
    grid = [float(g) for g in grid]
    got: list = []

    def dae_dict() -> dict:
        if not got:
            got.append(dae if isinstance(dae, dict) else dae())
        return got[0]

    if not enabled():
        return ca.integrator(name, solver, dae_dict(), t0, grid, opts)
    if compiler() is None:
        fallback_notice("no C compiler found (set SNAKEOCP_CC)", name, t_start)
        return ca.integrator(name, solver, dae_dict(), t0, grid, opts)
    f_name, identity = _identified(name, solver, dae_dict, known_as)
    extra = {"integrator": name, "solver": solver}

    def source() -> str:
        return _dae_source(_prepared(name, solver, dae_dict())[0], solver, dae_dict(), opts)

    lib, action = cached_library(f_name, identity, source, extra, None, build=False)
    if lib is None and action == "missing":
        if not eager() and not _seen_before(name, solver, t0, grid, opts, identity):
            # first use of this integrator (model, grid, options): compiling takes
            # seconds, so it pays only for integrators that come back; this one
            # runs on the VM and the DAE is compiled when it is asked for again
            REPORTS.append(CompileReport(name, "deferred", time.perf_counter() - t_start))
            return ca.integrator(name, solver, dae_dict(), t0, grid, opts)
        lib, action = cached_library(f_name, identity, source, extra, None)
    if lib is None:
        return ca.integrator(name, solver, dae_dict(), t0, grid, opts)
    try:
        F = ca.integrator(name, solver, _external(f_name, lib), t0, grid, opts)
    except RuntimeError as err:
        fallback_notice(f"loading {lib.name} failed: {err}", name, t_start)
        return ca.integrator(name, solver, dae_dict(), t0, grid, opts)
    REPORTS.append(CompileReport(name, action, time.perf_counter() - t_start, str(lib)))
    return F


#: the DAE Function and its cache identity per DAE dict asked for (the dict is kept,
#: so its id is not reused): the integrators of one model on several grids share them
_PREPARED: dict[int, tuple] = {}
_EXTERNALS: dict[str, ca.Function] = {}


def _prepared(name: str, solver: str, dae: dict) -> tuple[ca.Function, str]:
    """``(f, identity)``: the DAE as a Function of ``casadi.dyn_in()`` and what its
    library's key hashes (the solver and the serialised graph)."""
    values = tuple(sorted((k, id(v)) for k, v in dae.items()))
    hit = _PREPARED.get(id(dae))
    if hit is not None and hit[0] is dae and hit[1] == (name, solver, values):
        return hit[3], hit[4]
    empty = ca.SX(0, 1)
    f = ca.Function(f"{name}_dae", [dae.get(k, empty) for k in ca.dyn_in()],
                    [dae.get(k, empty) for k in ca.dyn_out()], ca.dyn_in(), ca.dyn_out())
    identity = f"{solver}\n{f.serialize()}"
    if len(_PREPARED) >= 32:
        _PREPARED.clear()
    # the values are kept too: a dict given again with an entry replaced is new
    _PREPARED[id(dae)] = (dae, (name, solver, values), tuple(dae.values()), f, identity)
    return f, identity


def _identified(name: str, solver: str, dae_dict, known_as: str | None) -> tuple[str, str]:
    """``(DAE Function's name, identity)``; with ``known_as`` the identity holds the
    digest of the DAE's serialisation from its record (``dae_dict()`` is called only
    to make a missing or damaged record)."""
    if known_as is None:
        f, identity = _prepared(name, solver, dae_dict())
        return f.name(), identity
    tag = sha256(known_as.encode()).hexdigest()[:32]
    record = cache_dir() / f"{name}_dae-{tag}.serial"
    try:
        digest = record.read_text().strip()
        if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise ValueError(digest)
    except (OSError, UnicodeDecodeError, ValueError):
        f, _ = _prepared(name, solver, dae_dict())
        digest = sha256(f.serialize().encode()).hexdigest()
        write_record(record, digest + "\n")
    return f"{name}_dae", f"{solver}\nserialised, sha256 {digest}"


def _external(name: str, lib) -> ca.Function:
    """The library's DAE as an external Function, loaded once per process."""
    key = f"{name}\0{lib}"
    if key not in _EXTERNALS:
        _EXTERNALS[key] = ca.external(name, str(lib))
    return _EXTERNALS[key]


def _seen_before(name: str, solver: str, t0: float, grid: list, opts: dict,
                 identity: str) -> bool:
    """Whether this integrator was asked for before (a ``.seen`` marker); marks it."""
    info = {"integrator": name, "solver": solver, "t0": float(t0), "grid": grid,
            "options": opts}
    key = sha256((json.dumps(info, sort_keys=True, default=str) + "\n"
                          + identity).encode()).hexdigest()[:32]
    seen = cache_dir() / f"{name}-{key}.seen"
    if seen.exists():
        return True
    try:
        seen.touch()
    except OSError:
        pass
    return False


def _dae_source(f: ca.Function, solver: str, dae: dict, opts: dict) -> str:
    """C source of ``f`` and of its Jacobian ``jac_<name>`` (what
    ``casadi.external`` differentiates with). The blocks the solver uses (its
    ``jacF``) are taken from the integrator CasADi builds on the SX graph, so the
    compiled Jacobian is the expression the VM would evaluate; the other blocks
    come from ``f.jacobian()``.

    Args:
        f: the DAE Function.
        solver: the integrator plugin.
        dae: the DAE as SX expressions.
        opts: the integrator options.
    """
    jac = f.jacobian()
    syms = [ca.SX.sym(jac.name_in(k), jac.sparsity_in(k)) for k in range(jac.n_in())]
    by_name = dict(zip(jac.name_in(), syms))
    every = dict(zip(jac.name_out(), jac.call(syms)))
    used = {}
    vm = ca.integrator("jacobian_source", solver, dae, 0.0, [1.0], opts)
    if vm.has_function("jacF"):
        jac_f = vm.get_function("jacF")
        used = dict(zip(jac_f.name_out(), jac_f.call([by_name[n] for n in jac_f.name_in()])))
    blocks = []
    for k, block in enumerate(jac.name_out()):
        value = used.get(block)
        ok = value is not None and value.sparsity() == jac.sparsity_out(k)
        blocks.append(value if ok else every[block])
    jac_named = ca.Function(f"jac_{f.name()}", syms, blocks, jac.name_in(), jac.name_out())
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    cg.add(jac_named)
    return cg.dump()
