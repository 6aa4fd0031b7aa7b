"""The resolved-settings files: written beside every result a command wrote.

See :mod:`snakeocp.cli._config` for the scenario files they rerun as.
"""

from __future__ import annotations

import datetime
import json
import math
import shlex
import sys
from pathlib import Path

from ._output import SETTINGS_HEADER as _HEADER
from ._output import atomic_write

__all__ = ["OUTPUT_DESTS", "settings_toml", "snapshot_outputs", "tomlable", "write_settings"]

#: destinations treated as "where the command writes its result"
OUTPUT_DESTS = ("out", "output", "out_dir", "output_dir", "outdir", "out_file")


def tomlable(v):
    """``v`` as a TOML-ready value (tuples as lists, other objects as strings).

    Args:
        v: the value.
    """
    if isinstance(v, tuple):
        v = list(v)
    if isinstance(v, list):
        return [tomlable(x) for x in v]
    if isinstance(v, (str, bool, int, float)) or v is None:
        return v
    return str(v)


# ------------------------------------------------------------------ writing
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)                # a TOML basic string is a JSON string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def settings_toml(command: str, settings: dict, argv=None) -> str:
    """The settings file's text: a header with the versions, then every setting.

    Args:
        command: the sub-command's name.
        settings: option name -> value (TOML-ready); None: an option left unset.
        argv: the command line, recorded in a comment.
    """
    import casadi

    from .. import __version__

    lines = [_HEADER,
             f"# written {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}"
             f" by snakeocp {__version__}, CasADi {casadi.__version__}, Python "
             f"{sys.version.split()[0]}",

             f"# rerun: snakeocp {command} --config <this file>"]
    if argv is not None:
        lines.append(f"# command line: snakeocp {shlex.join([command, *argv])}")
    lines.append("# every setting as the run used it, defaults and values the run decided "
                 "included; an option whose absence means none (no file, no current, no "
                 "bound, the degree form of a value recorded in its own unit) is "
                 "commented out")
    lines.append(f'command = "{command}"')
    lines.append(f"snakeocp_version = {_toml_value(__version__)}")
    lines.append(f"casadi_version = {_toml_value(casadi.__version__)}")
    for k, v in settings.items():
        if v is None or (isinstance(v, list) and any(x is None for x in v)):
            lines.append(f"# {k} = (unset)")
            continue
        lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def _candidate_paths(ns, actions) -> set[Path]:
    """Paths named by string options (``FILE`` or ``...=FILE``): possible results."""
    out = set()
    for a in actions.values():
        val = getattr(ns, a.dest, None)
        vals = val if isinstance(val, list) else [val]
        for v in vals:
            if isinstance(v, Path):
                v = str(v)
            if not isinstance(v, str) or not v or "\n" in v:
                continue
            for c in {v, v.rsplit("=", 1)[-1]}:
                if c:
                    out.add(Path(c))
    return out


def _stamp(p: Path):
    try:
        st = p.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


def snapshot_outputs(ns, actions: dict) -> dict:
    """Modification stamps of every path the options (``_settable_actions``) name,
    taken before the run."""
    return {p: _stamp(p) for p in _candidate_paths(ns, actions)}


def _targets(ns, before: dict) -> list[Path]:
    """Where settings go: beside each file the run created or changed, and inside
    each output folder (options ``--out``, ``--output``, ``--out-dir``, ...)."""
    out = []
    for p, stamp in sorted(before.items()):
        if p.is_file() and _stamp(p) != stamp and not p.name.endswith(".settings.toml"):
            out.append(p.with_name(p.name + ".settings.toml"))
    for dest in OUTPUT_DESTS:
        val = getattr(ns, dest, None)
        if isinstance(val, (str, Path)) and str(val) and Path(val).is_dir():
            out.append(Path(val) / "settings.toml")
    return list(dict.fromkeys(out))


def write_settings(ns, resolved: dict, argv=None) -> list[Path]:
    """Write the resolved settings beside every result the run wrote; the paths written.

    A result is a file named by an option (``--out FILE``, ``--netcdf FILE``,
    ``--heatmap M:X:Y=FILE``, ...) that the run created or changed, or an output
    folder. An existing file is only replaced if it is one of these settings files,
    and never the ``--config`` file the run read (a rerun leaves it as it was).
    """
    settings = dict(resolved["settings"])
    for key, value in getattr(ns, "resolved_settings", {}).items():   # decided at run time
        if settings.get(key) is None or settings.get(key) in ([], "auto"):   # auto: what ran
            settings[key] = tomlable(value)
    text = settings_toml(ns.command, settings, argv)
    config = Path(resolved["config"]) if resolved.get("config") else None
    written = []
    for target in _targets(ns, resolved.get("before", {})):
        if config is not None and target.exists() and target.samefile(config):
            continue                  # a rerun from this file leaves it as it is
        if target.exists() and not target.read_text().startswith(_HEADER):
            continue
        with atomic_write(target) as tmp:
            tmp.write_text(text)
        written.append(target)
    return written
