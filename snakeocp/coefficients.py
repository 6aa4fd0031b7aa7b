"""Coefficient files (TOML or JSON) that replace a model's preset.

A file holds a table of parameter values under the model's name or at top
level, for example::

    model = "control-oriented"
    [coefficients]
    c_t = 0.45
    c_n = 5.0
    mu_n = 0.4
    lambda_1 = 0.5
    lambda_2 = 20.0
    lambda_3 = 0.01
    amplitude_map = 0.18   # optional, m/rad (calibration output)

Keys are the fields of :class:`~snakeocp.params.ComplexParams` or
:class:`~snakeocp.params.ControlOrientedParams`; anything else is an error that
names the key.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import fields
from pathlib import Path

from .params import canonical_model_name, check_finite, params_class

__all__ = ["load_coefficient_file", "load_params", "save_coefficient_file"]

_EXTRA_KEYS = {"amplitude_map", "amplitude_map_lateral", "amplitude_map_eel",
               "amplitude_exponent", "amplitude_exponent_lateral", "amplitude_exponent_eel"}


def load_coefficient_file(path, *, kind: str = "coefficient file") -> dict:
    """The table a coefficient file holds (TOML or JSON, by suffix).

    Args:
        path: the file.
        kind: what the file is, for the messages (a gait schedule file is read
            through here too).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{kind} {path} does not exist")
    if path.is_dir():
        raise ValueError(f"{kind} {path} is a folder, not a file")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise ValueError(f"{kind} must end in .toml or .json, got {path.name}")
    try:
        text = path.read_bytes().decode("utf-8")
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except UnicodeDecodeError:
        raise ValueError(f"{kind} {path} is not UTF-8 text (a binary or "
                         f"UTF-16 file?)") from None
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"{kind} {path} is not valid "
                         f"{'JSON' if suffix == '.json' else 'TOML'}: {err}") from None
    except OSError as err:
        raise ValueError(f"{kind} {path} cannot be read: {err.strerror}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a table of coefficients")
    return data


def load_params(path, model: str, n_links: int = 10, *, required_n_links: int | None = None):
    """Parameters of ``model`` with the values in the file at ``path``.

    Args:
        path: the coefficient file; an unknown key is an error that names it.
        model: the model the parameters are for (a file naming another is refused).
        n_links: N, unless the file gives ``n_links``.
        required_n_links: N asked for elsewhere (e.g. ``--links``); a file giving
            another ``n_links`` is an error naming both.
    """
    data = load_coefficient_file(path)
    if data.get("kind") == "gait-schedule":      # snakeocp calibrate --schedule
        raise ValueError(f"{path} holds a gait schedule (coefficients that depend on the "
                         f"gait), which this command does not apply; `snakeocp simulate "
                         f"--model control-oriented --params {path}` does (and stability, "
                         f"animate, follow-path, optimise-gait, sweep, mpc), or load it "
                         f"with snakeocp.calibration.Schedule.load")
    declared = data.get("model")
    if declared is not None and declared != model:
        raise ValueError(f"{path}: the file is for model {declared!r}, not {model!r}")
    table = data.get("coefficients", {k: v for k, v in data.items() if k != "model"})
    if not isinstance(table, dict):
        raise ValueError(f"{path}: 'coefficients' must be a table of name = value, "
                         f"got {table!r}")
    cls = params_class(model)
    allowed = {f.name for f in fields(cls)}
    values = {}
    for key, val in table.items():
        if key in _EXTRA_KEYS:
            continue
        if key not in allowed:
            raise ValueError(f"{path}: unknown coefficient {key!r} for the {model} model; "
                             f"allowed: {sorted(allowed | _EXTRA_KEYS)}")
        if key == "current":
            if (not isinstance(val, list) or len(val) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               for v in val)):
                raise ValueError(f"{path}: coefficient 'current' must be a list of two "
                                 f"numbers [V_x, V_y] in m/s, got {val!r}")
            val = tuple(val)
        elif key == "n_links":
            if isinstance(val, bool) or not isinstance(val, int) or val < 2:
                raise ValueError(f"{path}: 'n_links' must be an integer >= 2, got {val!r}")
            if required_n_links is not None and val != required_n_links:
                raise ValueError(f"{path} gives n_links = {val} but {required_n_links} links "
                                 f"were asked for (--links); make them agree")
        elif not isinstance(val, (int, float)) or isinstance(val, bool):
            raise ValueError(f"{path}: coefficient {key!r} must be a number, got {val!r}")
        values[key] = val
    values.setdefault("n_links", n_links)
    base = cls.paper(values["n_links"])
    return base.replace(**values)


def save_coefficient_file(path, model: str, coefficients: dict, **extra) -> Path:
    """Write ``coefficients`` (and extra metadata) as JSON or TOML by suffix, in the
    layout :func:`load_params` reads: what it would refuse (an unknown key, a value
    out of range, a wrong type) is refused here, before anything is written.

    Args:
        path: the file to write (.toml or .json).
        model: the model's name, stored as ``model`` (aliases as in
            :func:`~snakeocp.params.canonical_model_name`).
        coefficients: the ``[coefficients]`` table.
        **extra: further top-level keys (numbers, strings, booleans and lists of
            them).
    """
    path = Path(path)
    if path.suffix.lower() not in (".json", ".toml"):
        raise ValueError(f"coefficient file must end in .toml or .json, got {path.name}")
    model = canonical_model_name(model) or model
    table = _checked_table(model, coefficients)
    for k, v in extra.items():
        if k in ("model", "coefficients") or not _plain(v):
            raise ValueError(f"extra key {k!r}: must be a new name whose value is a number, "
                             f"string, boolean or a list of them, got {v!r}")
    data = {"model": model, "coefficients": table, **extra}
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(data, indent=2) + "\n")
    else:
        lines = [f"{k} = {_toml(v)}" for k, v in data.items() if k != "coefficients"]
        lines.append("[coefficients]")
        lines += [f"{k} = {_toml(v)}" for k, v in table.items()]
        path.write_text("\n".join(lines) + "\n")
    return path


def _plain(v) -> bool:
    if isinstance(v, (list, tuple)):
        return all(_plain(x) and not isinstance(x, (list, tuple)) for x in v)
    return isinstance(v, (bool, int, str)) or (isinstance(v, float) and math.isfinite(v))


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return json.dumps(v)            # an int, or a string (a TOML basic string)


def _checked_table(model: str, coefficients) -> dict:
    """The table as :func:`load_params` would take it (ValueError naming the key)."""
    if not isinstance(coefficients, dict):
        raise TypeError(f"coefficients must be a dict of name: value, got "
                        f"{type(coefficients).__name__}")
    cls = params_class(model)
    allowed = {f.name for f in fields(cls)}
    table, values = {}, {}
    for key, val in coefficients.items():
        if key not in allowed | _EXTRA_KEYS:
            raise ValueError(f"unknown coefficient {key!r} for the {model} model; "
                             f"allowed: {sorted(allowed | _EXTRA_KEYS)}")
        if key == "n_links":
            if isinstance(val, bool) or int(val) != val or val < 2:
                raise ValueError(f"'n_links' must be an integer >= 2, got {val!r}")
            table[key] = int(val)
        elif key == "current":
            if not isinstance(val, (list, tuple)) or len(val) != 2:
                raise ValueError(f"'current' must be two numbers (V_x, V_y) in m/s, "
                                 f"got {val!r}")
            table[key] = [check_finite(f"current[{i}]", v) for i, v in enumerate(val)]
        else:
            table[key] = check_finite(f"coefficient {key!r}", val)
        if key not in _EXTRA_KEYS:
            values[key] = tuple(table[key]) if key == "current" else table[key]
    cls.paper(values.get("n_links", 10)).replace(**values)      # the ranges load_params checks
    return table
