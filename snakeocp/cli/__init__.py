"""The ``snakeocp`` command line.

Each sub-command lives in its own module in this package and exposes
``register(subparsers)``; :data:`COMMANDS` lists them. Conventions: ``--json``
prints exactly one JSON object on stdout in SI units (keys ending in ``_deg``
are degrees), with the run's ``warnings`` (``{quantity, value, range, unit,
message}``, see :mod:`snakeocp.validity`); human-readable output, warnings and
progress go to stderr, progress bars (tqdm) only when stderr is a terminal,
IPOPT's iterations as log lines (``--no-progress`` on every command turns both
off). Exit status: 0 success, 1 a failed solve or run (what was computed is
kept), 2 bad input (the message names the parameter or file), 3 an internal
error (a bug: one line on stderr, the traceback in a log file), 130 Ctrl-C.
Every command accepts
``--config FILE.toml`` (see :mod:`snakeocp.cli._config`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ._config import ConfigError, add_config_option, parse_command, write_settings
from ._interrupt import hard_stop_on_sigint
from ._output import check_outputs
from ._wording import in_option_words
from ..status import SolveFailure

from .. import __version__

__all__ = ["main", "COMMANDS"]


def _casadi_version() -> str:
    import casadi
    return casadi.__version__

#: sub-command modules, in the order ``--help`` lists them
COMMANDS = ["simulate", "reproduce", "animate", "sweep", "stability", "follow-path",
            "optimise-gait", "calibrate", "mpc", "cache"]


def _terminal_columns() -> int:
    """The terminal's width as ``shutil.get_terminal_size`` finds it (``COLUMNS``, else
    the terminal of stdout, else 80), without importing ``shutil`` (2 ms a run)."""
    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter at the same width (argparse makes one for every option it
    adds, to check the option's metavar, and imports ``shutil`` for the width)."""

    def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
        super().__init__(prog, indent_increment, max_help_position,
                         _terminal_columns() - 2 if width is None else width)


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose formatter is :class:`_HelpFormatter` unless given."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``snakeocp`` parser; with ``only`` (a command name) just that command is
    registered, so a run imports the modules of its own command and no other.

    Args:
        only: the one command to register (None, or a name not in
            :data:`COMMANDS`: all of them).
    """
    parser = _Parser(
        prog="snakeocp",
        description="Modelling, analysis and optimal control of underwater snake robots.")
    parser.add_argument("--version", action="version",
                        version=f"snakeocp {__version__} (CasADi {_casadi_version()})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    for name in [only] if only in COMMANDS else COMMANDS:
        importlib.import_module(f"snakeocp.cli.{name.replace('-', '_')}").register(sub)
    for name, sub_parser in sub.choices.items():     # every command reads scenario files
        add_config_option(sub_parser)
        module = importlib.import_module(f"snakeocp.cli.{name.replace('-', '_')}")
        if getattr(module, "OUTPUTS", None):
            sub_parser.add_argument("--overwrite", action="store_true",
                                    help="replace an existing output file that snakeocp "
                                         "did not write (never an input of the run)")
        if not any("--no-progress" in a.option_strings for a in sub_parser._actions):
            sub_parser.add_argument("--no-progress", action="store_true",
                                    help="no progress bar (bars are drawn only when stderr "
                                         "is a terminal)")
        if name != "cache":
            sub_parser.add_argument("--no-compile", action="store_true",
                                    help="evaluate the models with CasADi's virtual machine "
                                         "instead of compiled C (also: SNAKEOCP_NO_COMPILE=1)")
    parser._snakeocp_sub = sub
    return parser


def main(argv=None) -> int:
    """Run one ``snakeocp`` command; returns the exit status (2 for bad input).

    Run as the program (``argv`` None: the ``snakeocp`` script, ``python -m
    snakeocp``), the objects made by the imports, and at the end every object
    left, are frozen out of the garbage collector's reach (:func:`gc.freeze`):
    its collections during the run then do not walk the modules. Then the
    process ends at once (:func:`exit_now`): stdout and stderr flushed, the exit
    handlers run, and no teardown of the interpreter's modules and objects, which
    the operating system frees (7 ms of CPU of a Fig. 5 simulation), unless
    another thread still runs (then it returns and exits as usual).

    Args:
        argv: the arguments after the program name (default ``sys.argv[1:]``).
    """
    if argv is not None:
        return _main(list(argv))
    import gc

    try:
        status = _main(list(sys.argv[1:]), gc.freeze)
    finally:
        gc.freeze()
    exit_now(status)
    return status


def exit_now(status: int) -> None:
    """End the process with ``status`` without tearing the interpreter down: flush
    Python's stdout and stderr and C's stdio buffers, run the :mod:`atexit`
    handlers, then :func:`os._exit`. Returns (doing nothing) when another thread
    is alive or flushing fails (a closed pipe: the usual exit then reports it).

    Args:
        status: the exit status.
    """
    import threading

    if threading.active_count() > 1:
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError, AttributeError):
        return
    import atexit
    import ctypes

    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        ctypes.CDLL(None).fflush(None)      # what C libraries printed, buffered
    except (OSError, ValueError, AttributeError, TypeError):   # TypeError: Windows
        return
    os._exit(status)


def _main(argv: list, imported=None) -> int:
    """:func:`main`; ``imported()`` is called once the command's modules are loaded."""
    parser = build_parser(argv[0] if argv else None)
    if imported is not None:
        imported()
    choices = parser._snakeocp_sub.choices
    if not argv or argv[0] not in choices:
        parser.parse_args(argv)                 # prints help or the usage error
        return 2
    command, rest = argv[0], argv[1:]
    try:
        args, resolved = parse_command(choices[command], command, rest)
    except ConfigError as err:
        print(f"snakeocp {command}: error: {err}", file=sys.stderr)
        return 2
    from ._common import collect_warnings, set_progress
    set_progress(not getattr(args, "no_progress", False))
    if getattr(args, "no_compile", False):
        from .. import compiled
        compiled.set_enabled(False)
    try:
        outputs = getattr(sys.modules.get(args.func.__module__), "OUTPUTS", None)
        if outputs:
            check_outputs(args, outputs)
        with hard_stop_on_sigint(args.command), collect_warnings():
            status = int(args.func(args) or 0)
            for path in write_settings(args, resolved, rest):
                print(f"wrote {path}", file=sys.stderr)
        return status
    except (ValueError, FileNotFoundError) as err:      # in the options' words
        words = in_option_words(str(err), choices[command], args)
        print(f"snakeocp {args.command}: error: {words}", file=sys.stderr)
        return 2
    except SolveFailure as err:     # a run that failed (exit 1), not a bug
        print(f"snakeocp {args.command}: the run failed: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as err:
        words = f": {err}" if str(err) else ""
        print(f"snakeocp {args.command}: interrupted{words}", file=sys.stderr)
        return 130
    except OSError as err:          # a full disk, a file gone or locked: not a bug
        where = f" ({err.filename})" if err.filename else ""
        print(f"snakeocp {args.command}: error: {err.strerror or err}{where}", file=sys.stderr)
        return 1
    except Exception as err:        # a bug: one line here, the traceback in a log file
        log = _log_traceback(command, rest)
        print(f"snakeocp {args.command}: internal error ({type(err).__name__}: {err}); this "
              f"is a bug, please report it with the traceback kept in {log}", file=sys.stderr)
        return INTERNAL_ERROR


#: the exit status of an unexpected internal error (a bug)
INTERNAL_ERROR = 3


def _log_traceback(command: str, argv: list) -> str:
    """Write the current exception's traceback and the command line to a log file
    (``$XDG_CACHE_HOME/snakeocp/logs``, else ``~/.cache/snakeocp/logs``); its path."""
    import datetime
    import os
    import shlex
    import tempfile
    import traceback
    from pathlib import Path

    text = (f"snakeocp {__version__}: snakeocp {shlex.join([command, *map(str, argv)])}\n"
            + traceback.format_exc())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    for folder in (base / "snakeocp" / "logs", Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"snakeocp-{command}-{stamp}-{os.getpid()}.log"
            path.write_text(text)
            return str(path)
        except OSError:
            continue
    return "(no log: no writable folder)"


if __name__ == "__main__":
    sys.exit(main())
