"""The file of a :class:`~.schedule.Schedule`: strict tables, TOML writer.

The layout (TOML or JSON)::

    model = "control-oriented"
    kind = "gait-schedule"
    format_version = 1
    n_links = 10
    lambda_3 = 0.01
    [envelope]                 # N, gains and complex-model variant of the calibration
    [envelope.lateral]         # alpha_deg, omega_deg, beta_deg = [low, high]
    [schedule.lateral.amplitude_map]   # terms = [[i, j, k], ...], log_coefficients = [...]
    ...
    [metadata]                 # design, validation, versions (free-form)

Every table but ``metadata`` is strict: an unknown or a missing key is an error
that names it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..coefficients import load_coefficient_file
from ..gaits import PATTERNS

__all__ = ["FILE_MODEL", "FILE_KIND", "checked_values", "is_schedule_file", "read_table",
           "schedule_from_dict", "schedule_to_dict", "to_toml", "write_table"]

#: what a schedule file declares as its model and kind
FILE_MODEL = "control-oriented"
FILE_KIND = "gait-schedule"


def schedule_to_dict(schedule) -> dict:
    """The file's tables for ``schedule``.

    Args:
        schedule: a :class:`~.schedule.Schedule`.
    """
    sched = {pat: {q: {"terms": [list(t) for t in p.terms],
                       "log_coefficients": list(p.coefficients)}
                   for q, p in schedule.quantities[pat].items()}
             for pat in PATTERNS}
    env = {pat: {f"{k}_deg": list(v) for k, v in schedule.envelope[pat].items()}
           for pat in PATTERNS}
    env.update(schedule.fixed)
    return {"model": FILE_MODEL, "kind": FILE_KIND, "format_version": 1,
            "n_links": int(schedule.n_links), "lambda_3": float(schedule.lambda_3),
            "envelope": env, "schedule": sched, "metadata": schedule.metadata}


def schedule_from_dict(d: dict, source: str, *, quantities, fixed_keys, gait_parameters,
                       optional_quantities=()) -> dict:
    """The parts of a schedule from the tables ``d`` (strict): ``{"quantities":
    {pattern: {name: (terms, log_coefficients)}}, "lambda_3", "n_links", "envelope",
    "fixed", "metadata"}``.

    Args:
        d: the tables (as :func:`schedule_to_dict` writes them).
        source: where they come from (for messages).
        quantities: the names every pattern's schedule must hold.
        optional_quantities: the names a pattern's schedule may hold as well.
        fixed_keys: the names of the envelope's fixed entries (N, gains, ...).
        gait_parameters: the gait parameters of the envelope (``alpha``, ...).
    """
    _keys(d, {"model", "kind", "format_version", "n_links", "lambda_3", "envelope",
              "schedule"}, {"metadata"}, source)
    if d["model"] != FILE_MODEL or d["kind"] != FILE_KIND:
        raise ValueError(f"{source}: not a {FILE_MODEL} {FILE_KIND} "
                         f"(model {d['model']!r}, kind {d['kind']!r})")
    if int(d["format_version"]) != 1:
        raise ValueError(f"{source}: format_version {d['format_version']} is not supported (1)")
    env_in = d["envelope"]
    _keys(env_in, set(PATTERNS) | set(fixed_keys), set(), f"{source}: [envelope]")
    envelope = {}
    for pat in PATTERNS:
        _keys(env_in[pat], {f"{p}_deg" for p in gait_parameters}, set(),
              f"{source}: [envelope.{pat}]")
        envelope[pat] = {p: tuple(float(x) for x in env_in[pat][f"{p}_deg"])
                         for p in gait_parameters}
        for p, span in envelope[pat].items():
            if not (len(span) == 2 and math.isfinite(span[0]) and span[0] < span[1] < math.inf):
                raise ValueError(f"{source}: [envelope.{pat}] {p}_deg must be [low, high] with "
                                 f"low < high, finite, got {list(span)}")
    q = {}
    _keys(d["schedule"], set(PATTERNS), set(), f"{source}: [schedule]")
    for pat in PATTERNS:
        _keys(d["schedule"][pat], set(quantities), set(optional_quantities),
              f"{source}: [schedule.{pat}]")
        q[pat] = {}
        for name in [n for n in (*quantities, *optional_quantities) if n in d["schedule"][pat]]:
            entry = d["schedule"][pat][name]
            _keys(entry, {"terms", "log_coefficients"}, set(),
                  f"{source}: [schedule.{pat}.{name}]")
            q[pat][name] = (tuple(tuple(t) for t in entry["terms"]),
                            tuple(entry["log_coefficients"]))
    return {"quantities": q, "lambda_3": float(d["lambda_3"]), "n_links": int(d["n_links"]),
            "envelope": envelope, "fixed": {k: env_in[k] for k in fixed_keys},
            "metadata": dict(d.get("metadata", {}))}


def write_table(d: dict, path) -> Path:
    """Write the tables ``d`` as TOML (``.toml``) or JSON (``.json``); the path.

    Args:
        d: the tables (:func:`schedule_to_dict`).
        path: the file.
    """
    path = Path(path)
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(d, indent=2) + "\n")
    elif path.suffix.lower() == ".toml":
        path.write_text(to_toml(d))
    else:
        raise ValueError(f"a schedule file must end in .toml or .json, got {path.name}")
    return path


def checked_values(values: dict, point, source: str) -> dict:
    """``values`` (``{quantity: value}`` of a schedule at ``point``), refused when one
    is not a finite positive number (a log-polynomial that overflows, or underflows
    to 0, at this gait), naming the file's section and the gait.

    Args:
        values: the quantities' values at the gait.
        point: the gait (:class:`~.schedule.GaitPoint`).
        source: the schedule's file ('' for a schedule built in memory).
    """
    bad = [(q, v) for q, v in values.items() if not (math.isfinite(v) and v > 0)]
    if bad:
        q, v = bad[0]
        g = point.degrees
        where = f"{source}: " if source else "the schedule's "
        raise ValueError(
            f"{where}[schedule.{point.pattern}.{q}] gives {v:g} at the gait alpha = "
            f"{g['alpha']:.4g} deg, omega = {g['omega']:.4g} deg/s, beta = {g['beta']:.4g} "
            "deg (its log-polynomial leaves the floating-point range there): not a usable "
            "schedule at this gait")
    return values


def read_table(path) -> dict:
    """The tables of a TOML or JSON file (by suffix), read as a coefficient file is
    (:func:`snakeocp.coefficients.load_coefficient_file`: a folder, binary text or
    a syntax error is a ValueError naming the file).

    Args:
        path: the file.
    """
    return load_coefficient_file(path, kind="schedule file")


def is_schedule_file(path) -> bool:
    """True when the coefficient file at ``path`` holds a gait schedule.

    Args:
        path: the file.
    """
    try:
        d = read_table(path)
    except (OSError, ValueError):
        return False
    return isinstance(d, dict) and d.get("kind") == FILE_KIND


def _keys(d: dict, required: set, optional: set, where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a table, got {type(d).__name__}")
    unknown = set(d) - required - optional
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; allowed "
                         f"{sorted(required | optional)}")
    missing = required - set(d)
    if missing:
        raise ValueError(f"{where}: missing key(s) {sorted(missing)}")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    if v is None:
        return '""'
    if isinstance(v, (np.floating, np.integer)):
        return _toml_value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(d: dict, prefix: str = "") -> str:
    """``d`` as TOML text (lists of tables as arrays of tables).

    Args:
        d: the tables.
        prefix: the dotted name of ``d`` (for nested tables).
    """
    lines, tables, arrays = [], [], []
    for k, v in d.items():
        key = json.dumps(str(k)) if not str(k).replace("_", "").isalnum() else str(k)
        if isinstance(v, dict):
            tables.append((key, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((key, v))
        else:
            lines.append(f"{key} = {_toml_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, v in tables:
        name = f"{prefix}{key}"
        out += f"\n[{name}]\n" + to_toml(v, name + ".")
    for key, v in arrays:
        name = f"{prefix}{key}"
        for item in v:
            out += f"\n[[{name}]]\n" + to_toml(item, name + ".")
    return out
