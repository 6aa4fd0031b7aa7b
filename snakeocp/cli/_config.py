"""Scenario files: every sub-command reads its settings from ``--config FILE.toml``.

The file is flat: its keys are the command's long option names, with dashes or
underscores (``t-final = 200`` or ``t_final = 200``), values of the option's type::

    command = "simulate"        # optional; checked against the sub-command
    model = "complex"
    scenario = "fig5"
    rtol = 1e-6
    offset = ["40:70:0.0404", "130:160:-0.0404"]    # repeatable option: a list
    window = [20.0, 40.0]                             # option with 2 values: a list
    json = true                                       # flag: true or false

Nothing here knows the commands: the keys, types, choices and number of values
come from the sub-parser's argparse actions, so a command added later gets
``--config`` without a change to its module. Options given on the command line
override the file. After the command has run, the resolved settings (every
option, whether from the command line, the file or the default, and the values
a command decided at run time for options left unset, ``resolved_settings`` on
the namespace; plus ``snakeocp_version`` and ``casadi_version``) are written as
TOML next to each result it wrote: ``<file>.settings.toml`` beside every file
named by an option that the run created or changed (inputs are left alone),
``settings.toml`` inside an output folder (``--out DIR``). That file reruns the study:
``snakeocp CMD --config <that file>``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ._settings import (OUTPUT_DESTS, settings_toml, snapshot_outputs, tomlable,
                        write_settings)

__all__ = ["ConfigError", "add_config_option", "parse_command", "load_config",
           "write_settings", "settings_toml", "OUTPUT_DESTS"]

#: destinations that are not settings of the study
_SKIP_DESTS = {"help", "config", "func", "command", "version", "overwrite"}


class ConfigError(ValueError):
    """A scenario file that cannot be used; the message names the key."""


def add_config_option(parser: argparse.ArgumentParser) -> None:
    if any("--config" in a.option_strings for a in parser._actions):
        return
    parser.add_argument("--config", metavar="FILE.toml",
                        help="read this command's settings from a TOML (or JSON) file; "
                             "options on the command line override it")


# ------------------------------------------------------------------ actions
def _settable_actions(parser) -> dict[str, argparse.Action]:
    """Long option name without dashes -> action, for every option a file may set."""
    out = {}
    for a in parser._actions:
        if a.dest in _SKIP_DESTS or not a.option_strings:
            continue
        if isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
            continue
        longs = [s for s in a.option_strings if s.startswith("--")]
        name = (longs[0] if longs else a.option_strings[0]).lstrip("-")
        out[name] = a
    return out


def _kind(a: argparse.Action) -> str:
    if isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction,
                      argparse.BooleanOptionalAction)):
        return "flag"
    if isinstance(a, argparse._CountAction):
        return "count"
    if isinstance(a, (argparse._AppendAction, argparse._ExtendAction)):
        return "append"
    if isinstance(a, argparse._StoreConstAction):
        return "const"
    return "store"


def _type_words(a: argparse.Action) -> str:
    t = a.type
    if a.choices is not None:
        return "one of " + ", ".join(repr(c) for c in a.choices)
    if t is int:
        return "an integer"
    if t is float:
        return "a number"
    if t is None or t is str:
        return "a string"
    what = a.metavar if isinstance(a.metavar, str) else getattr(t, "__name__", "value")
    return f"a string of the form {what}"


def _n_values(a: argparse.Action):
    """Number of values one occurrence takes: None (one scalar), int, '+' or '*'."""
    if a.nargs in (None, "?"):
        return None
    return a.nargs


def _expected(a: argparse.Action) -> str:
    kind, n, one = _kind(a), _n_values(a), _type_words(a)
    if kind == "flag":
        return "true or false"
    if kind == "count":
        return "a non-negative integer"
    if kind == "const":
        return "true or false"
    if n is None:
        item = one
    elif isinstance(n, int):
        item = f"a list of {n} values, each {one}"
    else:
        item = f"a list of values, each {one}"
    if kind == "append":
        return f"a list, each entry {item}" if n is not None else f"{one}, or a list of them"
    return item


def _convert_scalar(a: argparse.Action, key: str, value):
    """One value as the action's type would produce it from the command line."""
    t = a.type
    if isinstance(value, (dict, list)):
        raise ConfigError(f"key '{key}' must be {_type_words(a)}, got a "
                          f"{'table' if isinstance(value, dict) else 'list'}")
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"key '{key}' must be a number, got {value!r} "
                              f"({type(value).__name__})")
        out = float(value)
        if not math.isfinite(out):
            raise ConfigError(f"key '{key}' must be a finite number, got {value!r}")
    elif t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"key '{key}' must be an integer, got {value!r} "
                              f"({type(value).__name__})")
        out = value
    elif t is None or t is str:
        if not isinstance(value, str):
            raise ConfigError(f"key '{key}' must be a string, got {value!r} "
                              f"({type(value).__name__})")
        out = value
    else:                                          # a custom parser of strings
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ConfigError(f"key '{key}' must be {_type_words(a)}, got {value!r}")
        try:
            out = t(str(value))
        except (ValueError, TypeError, argparse.ArgumentTypeError) as err:
            raise ConfigError(f"key '{key}' must be {_type_words(a)}, got {value!r}: "
                              f"{err}") from None
    if a.choices is not None and out not in a.choices:
        import difflib
        close = difflib.get_close_matches(str(out), [str(c) for c in a.choices], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"key '{key}' must be one of "
                          f"{', '.join(repr(c) for c in a.choices)}; got {value!r}{hint}")
    return out


def _convert_occurrence(a, key, value):
    """The value of one occurrence of the option (scalar, or list for nargs)."""
    n = _n_values(a)
    if n is None:
        return _convert_scalar(a, key, value)
    if not isinstance(value, list):
        raise ConfigError(f"key '{key}' must be {_expected(a)}, got {value!r}")
    if isinstance(n, int) and len(value) != n:
        raise ConfigError(f"key '{key}' must be a list of {n} values, got {len(value)}: "
                          f"{value!r}")
    if n == "+" and not value:
        raise ConfigError(f"key '{key}' must be a non-empty list")
    return [_convert_scalar(a, f"{key}[{i}]", v) for i, v in enumerate(value)]


def convert_value(a: argparse.Action, key: str, value):
    """The Python value the option would hold, from a TOML value; ConfigError if wrong."""
    kind = _kind(a)
    if kind in ("flag", "const"):
        if not isinstance(value, bool):
            raise ConfigError(f"key '{key}' must be true or false, got {value!r} "
                              f"({type(value).__name__})")
        if kind == "flag":
            return not value if isinstance(a, argparse._StoreFalseAction) else value
        return a.const if value else a.default
    if kind == "count":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(f"key '{key}' must be a non-negative integer, got {value!r}")
        return value
    if kind == "append":
        items = value if isinstance(value, list) else [value]
        if _n_values(a) is None:
            return [_convert_scalar(a, f"{key}[{i}]", v) for i, v in enumerate(items)]
        if not isinstance(value, list) or not all(isinstance(v, list) for v in value):
            raise ConfigError(f"key '{key}' must be {_expected(a)}, got {value!r}")
        return [_convert_occurrence(a, f"{key}[{i}]", v) for i, v in enumerate(items)]
    return _convert_occurrence(a, key, value)


# ------------------------------------------------------------------ files
def load_config(path, parser, command: str) -> tuple[dict, dict]:
    """Read and validate ``path`` for ``parser``: ``({dest: value}, {name: raw value})``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--config: no such file: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"--config {path}: not UTF-8 text (a binary or UTF-16 file?)") from None
    except OSError as err:
        raise ConfigError(f"--config {path}: cannot be read: {err.strerror}") from None
    import tomllib                  # here: only a run with --config reads TOML

    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"--config {path}: not valid "
                          f"{'JSON' if path.suffix.lower() == '.json' else 'TOML'}: {err}"
                          ) from None
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path}: the file must hold key = value pairs")
    data = dict(data)
    cmd = data.pop("command", None)
    _note_versions(path, data.pop("snakeocp_version", None), data.pop("casadi_version", None))
    if cmd is not None and cmd != command:
        raise ConfigError(f"key 'command' in {path} is {cmd!r}, but this is "
                          f"'snakeocp {command}'")
    actions = _settable_actions(parser)
    names = sorted(actions)
    by_norm = {n.replace("_", "-"): n for n in names}     # dashes and underscores alike
    values, raw = {}, {}
    for key, value in data.items():
        name = by_norm.get(key.replace("_", "-"), key)
        if name not in actions:
            import difflib
            close = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"unknown key '{key}' in {path} for 'snakeocp {command}'{hint} "
                              f"(valid keys: {', '.join(names)})")
        if isinstance(value, dict):
            raise ConfigError(f"key '{key}' in {path} is a table; scenario files are flat "
                              f"key = value pairs (expected {_expected(actions[name])})")
        a = actions[name]
        if a.dest in values:
            raise ConfigError(f"key '{key}' in {path} sets the same option as another key")
        values[a.dest] = convert_value(a, key, value)
        raw[name] = value
    return values, raw


def _note_versions(path, package, casadi_version) -> None:
    """Say on stderr when a settings file was written by other versions than this run's."""
    import casadi

    from .. import __version__

    for what, then, now in (("snakeocp", package, __version__),
                            ("CasADi", casadi_version, casadi.__version__)):
        if then is not None and str(then) != now:
            print(f"note: {path} was written with {what} {then}; this is {what} {now} "
                  "(results may differ)", file=sys.stderr)


class _Unset(list):
    """Marks an option not given on the command line (a list, so append works)."""

    def __repr__(self):
        return "<unset>"


def _record_raw(a: argparse.Action, store: dict):
    """Wrap a custom type so the strings the command line gave are kept."""
    orig = a.type

    def conv(s):
        store.setdefault(a.dest, []).append(s)
        return orig(s)

    conv.__name__ = getattr(orig, "__name__", "value")
    a.type = conv


def parse_command(parser: argparse.ArgumentParser, command: str, argv: list[str]):
    """Parse ``argv`` for one sub-command with ``--config`` support.

    Returns the namespace (with ``command`` set) and a dict with the resolved
    settings ``settings`` (TOML-ready) and the ``config`` path, or None.
    """
    add_config_option(parser)
    pre = argparse.ArgumentParser(add_help=False, formatter_class=parser.formatter_class)
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(argv)
    actions = _settable_actions(parser)
    file_values, file_raw = {}, {}
    if known.config and not any(s in ("-h", "--help") for s in argv):
        file_values, file_raw = load_config(known.config, parser, command)
        for a in actions.values():
            if a.dest in file_values:
                a.required = False
    custom = {a.dest: a for a in actions.values()
              if a.type not in (None, int, float, str) and _kind(a) in ("store", "append")}
    cli_raw: dict[str, list] = {}
    for a in custom.values():
        _record_raw(a, cli_raw)
    unset = {a.dest: _Unset() for a in actions.values()}
    ns = argparse.Namespace(**unset)
    ns = parser.parse_args(argv, namespace=ns)
    settings, chosen, changed = {}, set(), set()
    for name, a in actions.items():
        val = getattr(ns, a.dest)
        given = val is not unset[a.dest]
        if given or a.dest in file_values:
            chosen.add(a.dest)
        if given:
            _check_finite(a, name, val)
            raw = _raw_from_cli(a, val, cli_raw.get(a.dest, []))
        elif a.dest in file_values:
            val, raw = file_values[a.dest], file_raw[name]
        else:
            val = a.default
            if isinstance(val, str) and a.type is not None and a.dest not in custom:
                val = a.type(val)
            raw = val
        setattr(ns, a.dest, val)
        settings[name] = _setting(a, val, raw)
        if given and known.config and (a.dest not in file_values or settings[name] != _setting(
                a, file_values[a.dest], file_raw[name])):
            changed.add(a.dest)
    ns.command = command
    ns.given_options = frozenset(chosen)    # set on the command line or in the file
    ns.config_changes = frozenset(changed)  # set on the command line, unlike the file
    return ns, {"settings": settings, "config": known.config,
                "before": snapshot_outputs(ns, actions)}


def _setting(a: argparse.Action, val, raw):
    """The settings file's value of option ``a`` holding ``val`` (``raw`` as written)."""
    kind = _kind(a)
    if kind == "flag":             # the key says whether the option is "on"
        raw = (not val) if isinstance(a, argparse._StoreFalseAction) else bool(val)
    elif kind == "const":
        raw = val == a.const
    return tomlable(raw)


def _check_finite(a: argparse.Action, name: str, val) -> None:
    """A number on the command line must be finite, as in a file (NaN or inf would
    reach the models and solvers); ConfigError naming the option."""
    if a.type is not float:
        return
    items = val if isinstance(val, (list, tuple)) else [val]
    for v in (y for x in items for y in (x if isinstance(x, (list, tuple)) else [x])):
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"--{name} must be a finite number, got {v!r}")


def _raw_from_cli(a, val, strings):
    if a.dest and a.type not in (None, int, float, str) and strings:
        kind, n = _kind(a), _n_values(a)
        if kind == "store" and n is None:
            return strings[-1]
        if kind == "store":
            return strings[-len(val):]
        if n is None:
            return strings[-len(val):]
        total = sum(len(v) for v in val)
        flat, out, i = strings[-total:], [], 0
        for v in val:
            out.append(flat[i:i + len(v)])
            i += len(v)
        return out
    return val
