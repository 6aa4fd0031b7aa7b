"""A scripted fuzz of every command (issue 14, acceptance): each option of each
sub-command gets wrong types, NaN, inf, zero, negative and huge values, empty
strings, binary files, folders and missing paths; each command gets malformed
and binary ``--config`` files (one wrong-typed key per option) and output paths
that exist, sit in a read-only folder or name an input.

The table is generated from the sub-commands' argparse parsers, so an option
added later is fuzzed without a change here. Every case runs in-process through
:func:`snakeocp.cli.main` on a small base command line (a 3-link model, a short
run) under a time limit, and a few run as real processes. Each case must:

- exit 0, 1 (a failed run) or 2 (bad input), never 3 (an internal error: a bug)
  nor let an exception out of ``main`` (argparse's own exit 2 excepted);
- print no Python traceback;
- finish within the time limit (no hang);
- name the option, the config key or the file when it refuses (exit 2);
- refuse NaN, an empty string and text where a number is asked;
- create no file under an asked output name when it fails, leave no
  temporary file, and leave an existing file it refuses untouched.

A deterministic 1/25 of the table (and a binary config file, a read-only
folder and a foreign file for every command) runs in the fast set, all of it with
``--runslow``. ``python tests/test_fuzz_cli.py [COMMAND...]`` runs the whole
table outside pytest and prints the violations, one line each.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

import pytest

#: the base command line of each command: small and quick (about 1 s each);
#: "{d}" is the case's own folder
BASE = {
    "simulate": ["--model", "control-oriented", "--links", "3", "--t-final", "0.5",
                 "--dt", "0.1", "--out", "{d}/run.csv"],
    "reproduce": ["--out", "{d}/figures"],
    "animate": ["--model", "control-oriented", "--links", "3", "--t-final", "0.5",
                "--fps", "2", "--dpi", "20", "--out", "{d}/anim.gif"],
    "sweep": ["--model", "control-oriented", "--grid", "omega_deg=60", "--set", "N=3",
              "--periods", "1", "--average-periods", "1", "--workers", "1",
              "--out", "{d}/store.jsonl"],
    "stability": ["--model", "control-oriented", "--pattern", "lateral", "--links", "3",
                  "--max-iter", "2"],
    "follow-path": ["--model", "control-oriented", "--links", "3", "--t-final", "1",
                    "--dt", "0.5", "--out", "{d}/path.csv"],
    "optimise-gait": ["--model", "control-oriented", "--pattern", "lateral", "--objective",
                      "speed", "--links", "3", "--intervals", "4", "--max-iter", "60",
                      "--no-resimulate", "--out", "{d}/gait.csv"],
    "calibrate": ["--gait-set", "small", "--links", "3", "--samples-per-period", "4",
                  "--max-iter", "30", "--no-identifiability", "--data", "{d}/data.nc",
                  "--out", "{d}/coef.toml"],
    "mpc": ["--plant", "control-oriented", "--links", "3", "--t-final", "0.3",
            "--horizon", "0.5", "--out", "{d}/mpc.csv"],
    "cache": ["info"],
}

#: commands whose work is too long for a fuzz case (minutes): the work is replaced
#: by a stand-in that records that every check was passed (module, function)
STAND_INS = {"reproduce": ("snakeocp.cli.reproduce", "reproduce_figures")}

#: one case in FAST_SHARE (chosen by a hash of its id) runs in the fast set
FAST_SHARE = 25

#: seconds a case may take in-process before it counts as a hang
TIME_LIMIT = 90.0

#: options that take no fuzzed value (flags, or handled by the config cases)
_SKIP = {"--help", "--config"}

_FLOAT = ["nan", "inf", "-inf", "0", "-1", "1e300", "1e-300", "", "abc"]
_INT = ["0", "-1", "1000000000000", "", "abc", "2.5", "nan"]
_TEXT = ["", "abc", "=:,", "{d}/binary.bin", "{d}", "{d}/missing/x"]
_CUSTOM = ["", "abc", "nan:nan:nan", "1:0:1e300", "0:1:inf", "c_t=nan", "c_t=-1", "=1"]
#: values always wrong for a number (besides these, inf where a finite one is asked)
_NEVER_A_NUMBER = {"nan", "", "abc", "2.5"}

#: extra values for options that take a small language of their own
EXTRA = {
    ("sweep", "--grid"): ["alpha=nan", "omega_deg=60:90:0", "omega_deg=60:90:-3",
                          "omega_deg=60:90:1000000000", "alpha=", "=1", "N=2.5", "N=0",
                          "bogus=1", "alpha=1e300", "alpha=0.01,nan"],
    ("sweep", "--random"): ["omega_deg=90:60", "omega_deg=nan:60", "alpha=", "bogus=0:1"],
    ("sweep", "--set"): ["N=1", "N=2.5", "kp=nan", "kp=-1", "bogus=1", "N=", "=3"],
    ("sweep", "--heatmap"): ["x:y:z=", "mean_forward_velocity:omega:alpha={d}/h.png",
                             "mean_forward_velocity:omega_deg:omega_deg={d}/h.png",
                             ":::"],
    ("sweep", "--scheduler"): ["tcp://", "foo", "tcp://127.0.0.1:1", "tcp://[::1"],
    ("calibrate", "--free"): ["c_t,c_t", "bogus", ",", "lambda_3"],
    ("calibrate", "--fix"): ["c_t=0", "c_t=inf", "bogus=1", "c_t=1=2"],
    ("follow-path", "--path"): ["circle", "{d}/binary.bin", "{d}"],
    ("animate", "--path"): ["circle", "{d}/binary.bin"],
}

# ------------------------------------------------------------------ the table


@dataclasses.dataclass(frozen=True)
class Case:
    """One fuzzed command line: ``command`` with ``option`` set to ``tokens``
    (or a ``--config`` file holding ``config`` bytes), on the command's base line."""

    command: str
    option: str
    label: str
    tokens: tuple[str, ...] = ()
    config: bytes | None = None
    setup: str = ""                 # "foreign", "readonly", "unreadable", "input"

    @property
    def id(self) -> str:
        return f"{self.command}|{self.option}|{self.label}"


def _parser():
    from snakeocp.cli import build_parser
    return build_parser()


def _value_actions(sub: argparse.ArgumentParser):
    for a in sub._actions:
        if not a.option_strings or a.option_strings[-1] in _SKIP:
            continue
        if a.nargs == 0:                                    # a flag
            continue
        yield a


def _values(command: str, a: argparse.Action) -> list[list[str]]:
    option = a.option_strings[-1]
    if a.choices is not None:
        one = ["", "bogus"]
    elif a.type is float:
        one = _FLOAT
    elif a.type is int:
        one = _INT
    elif a.type in (None, str):
        one = _TEXT
    else:
        one = _CUSTOM
    one = one + EXTRA.get((command, option), [])
    if isinstance(a.nargs, int):
        n = a.nargs
        return [[v] * n for v in one] + [["0"] * (n - 1) + ["nan"]]
    return [[v] for v in one]


def _config_cases(command: str, sub) -> list[Case]:
    """Malformed and binary files, and one wrong-typed key per option."""
    out = [Case(command, "--config", "binary", config=b"\x00\x01\xff\xfe\x89PNG"),
           Case(command, "--config", "utf-16", config="links = 3\n".encode("utf-16")),
           Case(command, "--config", "not-toml", config=b"[[[ = \n"),
           Case(command, "--config", "unknown-key", config=b"no_such_option = 1\n"),
           Case(command, "--config", "other-command", config=b'command = "nope"\n'),
           Case(command, "--config", "folder", tokens=("{d}",)),
           Case(command, "--config", "missing", tokens=("{d}/missing.toml",)),
           Case(command, "--config", "unreadable", config=b"", setup="unreadable")]
    for a in sub._actions:
        if not a.option_strings or a.option_strings[-1] in _SKIP:
            continue
        key = a.option_strings[-1].lstrip("-")
        wrong = ["[1, 2]", '"text"', "nan", "{x = 1}"] if a.nargs != 0 else ['"yes"', "1"]
        for value in wrong:
            out.append(Case(command, "--config", f"{key}={value}",
                            config=f"{key} = {value}\n".encode()))
    return out


def _output_cases(command: str) -> list[Case]:
    import importlib
    module = importlib.import_module(f"snakeocp.cli.{command.replace('-', '_')}")
    out = []
    for dest, spec in (getattr(module, "OUTPUTS", None) or {}).items():
        option = "--" + dest.replace("_", "-")
        if spec.kind == "file":
            out.append(Case(command, option, "foreign-file", setup="foreign"))
            out.append(Case(command, option, "names-the-config", setup="input"))
        out.append(Case(command, option, "read-only-folder", setup="readonly"))
    return out


def all_cases(commands=None) -> list[Case]:
    """Every case of the table, for ``commands`` (default: all)."""
    sub = _parser()._snakeocp_sub.choices
    cases = []
    for command in commands or BASE:
        for a in _value_actions(sub[command]):
            option = a.option_strings[-1]
            for tokens in _values(command, a):
                cases.append(Case(command, option, "|".join(tokens) or "''", tuple(tokens)))
        cases += _config_cases(command, sub[command])
        cases += _output_cases(command)
    return cases


#: cases every command runs in the fast set, besides its hashed share
FAST_LABELS = ("binary", "read-only-folder", "foreign-file")


#: commands whose accepted cases take several seconds each (a fit): in the fast set only
#: through FAST_LABELS
SLOW_COMMANDS = {"calibrate"}


def _fast(case: Case) -> bool:
    if case.label in FAST_LABELS:
        return True
    return case.command not in SLOW_COMMANDS and zlib.crc32(case.id.encode()) % FAST_SHARE == 0


# ------------------------------------------------------------------ running one case


class Hang(BaseException):
    """A case ran past its time limit (a BaseException: no ``except Exception``
    of the command swallows it)."""


@dataclasses.dataclass
class Outcome:
    rc: int | None
    out: str
    err: str
    seconds: float
    escaped: BaseException | None = None
    reached_stand_in: bool = False
    before: dict = dataclasses.field(default_factory=dict)


def _argv(case: Case, d: Path) -> list[str]:
    base = [t.format(d=d) for t in BASE[case.command]]
    tokens = [t.format(d=d) for t in case.tokens]
    if case.config is not None or case.option == "--config":
        path = d / "config.toml"
        if case.config is not None:
            path.write_bytes(case.config)
        return [case.command, *base, "--config", *(tokens or [str(path)])]
    if not tokens:
        return [case.command, *base]
    argv, i = [], 0
    replaced = False
    while i < len(base):                      # replace the option's value in the base line
        if base[i] == case.option and not replaced:
            n = len(tokens)
            argv += [case.option, *tokens]
            i += 1 + n
            replaced = True
        else:
            argv.append(base[i])
            i += 1
    if not replaced:
        argv += [case.option, *tokens]
    return [case.command, *argv]


def _asked_outputs(case: Case, argv: list[str]) -> list[Path]:
    """The result files (not stores, not input-or-output data) the line asks for."""
    import importlib
    module = importlib.import_module(f"snakeocp.cli.{case.command.replace('-', '_')}")
    out = []
    for dest, spec in (getattr(module, "OUTPUTS", None) or {}).items():
        if spec.kind not in ("file", "dir"):
            continue
        option = "--" + dest.replace("_", "-")
        for i, t in enumerate(argv[:-1]):
            if t == option and argv[i + 1].strip():
                out.append(Path(argv[i + 1]))
    return out


#: set when a case's time limit fired (even if the command swallowed the Hang)
_FIRED = {"alarm": False}


@contextlib.contextmanager
def _time_limit(seconds: float):
    _FIRED["alarm"] = False

    def on_alarm(signum, frame):
        _FIRED["alarm"] = True
        raise Hang(f"no answer within {seconds:g} s")
    def last_resort():             # stuck in one C call that never returns to Python
        if not done.wait(seconds + 60.0):
            sys.__stderr__.write(f"\ntest_fuzz_cli: a case hangs inside compiled code "
                                 f"({seconds + 60:g} s); stopping the process\n")
            sys.__stderr__.flush()
            os._exit(124)

    done = threading.Event()
    threading.Thread(target=last_resort, daemon=True).start()
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        done.set()
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


class _StandIn(BaseException):
    """The command passed every check and reached its (stood-in) work."""


@contextlib.contextmanager
def _patched(case: Case, d: Path):
    """Stand-ins for long work, and the file system states of ``case.setup`` (as root
    the OS would not refuse, so ``os.access`` and ``open`` say what a user would meet)."""
    import builtins
    import importlib

    saved = []

    def patch(obj, name, value):
        saved.append((obj, name, getattr(obj, name)))
        setattr(obj, name, value)

    if case.command in STAND_INS:
        module, name = STAND_INS[case.command]

        def stand_in(*args, **kwargs):
            raise _StandIn(name)
        patch(importlib.import_module(module), name, stand_in)
    target = None
    if case.setup == "readonly":
        target = d / "ro"
    elif case.setup == "unreadable":
        target = d / "config.toml"
    if target is not None:
        real_access, real_open = os.access, builtins.open
        blocked = os.path.abspath(target)

        def access(p, mode, *a, **k):
            if os.path.abspath(p) == blocked and (
                    mode & os.W_OK if case.setup == "readonly" else mode & os.R_OK):
                return False
            return real_access(p, mode, *a, **k)

        def opener(file, mode="r", *a, **k):
            p = os.path.abspath(file) if isinstance(file, (str, Path)) else None
            if p is not None and (p == blocked or p.startswith(blocked + os.sep)):
                if case.setup == "unreadable" or any(c in mode for c in "wax+"):
                    raise PermissionError(13, "Permission denied", str(file))
            return real_open(file, mode, *a, **k)
        patch(os, "access", access)
        patch(builtins, "open", opener)
        patch(io, "open", opener)
    try:
        yield
    finally:
        for obj, name, value in reversed(saved):
            setattr(obj, name, value)


def _prepare(case: Case, d: Path) -> list[str]:
    (d / "binary.bin").write_bytes(bytes(range(256)) * 4)
    argv = _argv(case, d)
    if case.setup in ("foreign", "readonly", "input"):
        i = argv.index(case.option) if case.option in argv else -1
        suffix = Path(argv[i + 1]).suffix if i >= 0 else ".csv"
        if case.setup == "foreign":
            path = d / f"foreign{suffix}"
            path.write_text("my own data\n")
        elif case.setup == "readonly":
            (d / "ro").mkdir()
            path = d / "ro" / f"result{suffix}"
        else:
            path = d / f"settings{suffix}"
            path.write_text("")
            argv += ["--config", str(path)]
        if i >= 0:
            argv[i + 1] = str(path)
        else:
            argv += [case.option, str(path)]
    return argv


def run_case(case: Case, d: Path, limit: float = TIME_LIMIT) -> tuple[list[str], Outcome]:
    """Run ``case`` in-process in the empty folder ``d``; the argv and what happened."""
    from snakeocp.cli import main

    d.mkdir(parents=True, exist_ok=True)
    argv = _prepare(case, d)
    before = {p: _state(p) for p in _asked_outputs(case, argv)}
    out, err = io.StringIO(), io.StringIO()
    escaped, rc, reached = None, None, False
    t0 = time.perf_counter()
    try:
        with (contextlib.redirect_stdout(out), contextlib.redirect_stderr(err),
              _patched(case, d), _time_limit(limit)):
            try:
                rc = main(argv)
            except SystemExit as stop:          # argparse's usage error
                rc = stop.code if isinstance(stop.code, int) else 2
    except _StandIn:
        reached = True
    except BaseException as exc:                # a hang or an escaped error: a violation
        escaped = exc
    if _FIRED["alarm"] and not isinstance(escaped, Hang):
        escaped = Hang(f"no answer within {limit:g} s (the command caught the alarm)")
    return argv, Outcome(rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0,
                         escaped, reached, before)


def _state(path: Path):
    """What is at ``path``: None, "folder" with its entries, or the file's bytes."""
    try:
        if path.is_dir():
            return ("folder", sorted(os.listdir(path)))
        return path.read_bytes() if path.exists() else None
    except OSError as err:
        return ("unreadable", err.errno)


def _names(case: Case, argv: list[str]) -> list[str]:
    """What a refusal of ``case`` may name: the option (as flag, key or destination),
    a file of the command line."""
    key = case.option.lstrip("-")
    if case.option == "--config" and "=" in case.label:
        key = case.label.split("=", 1)[0]
    stem = key.removesuffix("-deg")                 # --omega-deg: "omega" is named
    names = {case.option, key, key.replace("-", "_"), "--" + key, stem, stem + " "}
    names |= {t for t in argv if os.sep in t} | {Path(t).name for t in argv if os.sep in t}
    values = [t.format(d="") for t in case.tokens]
    if case.option == "--config" and "=" in case.label:
        values.append(case.label.split("=", 1)[1].strip('"'))
    names |= {v for v in values if len(v) > 1}
    names |= {v.split("=", 1)[0] or "''" for v in values if "=" in v}
    return [n for n in names if n]


def _named(err: str, names: list[str]) -> bool:
    """True if ``err`` names one of ``names`` (a one-letter name as a word, ``N``)."""
    for n in names:
        if len(n) > 1 and n in err:
            return True
        if re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", err):
            return True
    return False


def violations(case: Case, argv: list[str], res: Outcome, d: Path) -> list[str]:
    """What ``case`` did wrong (empty: nothing)."""
    bad = []
    if isinstance(res.escaped, Hang):
        return [f"hang: {res.escaped}"]
    if res.escaped is not None:
        return [f"{type(res.escaped).__name__} escaped main: {res.escaped}"]
    text = res.err + res.out
    if "Traceback" in text:
        bad.append("a traceback reached the user")
    if res.reached_stand_in:
        rc = 0
    else:
        rc = res.rc
        if rc not in (0, 1, 2):
            last = res.err.strip().splitlines()[-1:] or ["(nothing on stderr)"]
            bad.append(f"exit {rc}: {last[0][:300]}")
    if rc == 2 and not _named(res.err, _names(case, argv)):
        bad.append(f"refusal names neither the option nor a file: {res.err.strip()[-300:]}")
    numeric = case.tokens and case.option != "--config" and case.setup == ""
    if numeric and rc != 2 and set(case.tokens) & _NEVER_A_NUMBER:
        action = _action(case)
        if action is not None and action.type in (int, float):
            bad.append(f"accepted {case.tokens!r} for a number (exit {rc})")
    if rc != 0:
        for path, before in res.before.items():
            if _state(path) != before:
                bad.append(f"failed (exit {rc}) but {path.name} was created or changed")
    if case.setup in ("foreign", "input"):
        i = argv.index(case.option) if case.option in argv else None
        if i is not None:
            p = Path(argv[i + 1])
            want = "my own data\n" if case.setup == "foreign" else ""
            if not p.is_file() or p.read_text() != want:
                bad.append(f"{p.name} (an existing file) was changed")
            if rc != 2:
                bad.append(f"an existing file {p.name} was not refused (exit {rc})")
    left = [p.name for p in d.rglob("*") if ".tmp" in p.name]
    if left:
        bad.append(f"temporary files left: {left}")
    return bad


def _action(case: Case):
    sub = _parser()._snakeocp_sub.choices[case.command]
    for a in sub._actions:
        if case.option in a.option_strings:
            return a
    return None


# ------------------------------------------------------------------ the tests
_CASES = all_cases()


@pytest.fixture(autouse=True)
def _logs_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=() if _fast(c)
                                               else pytest.mark.slow) for c in _CASES])
def test_fuzzed_command_line(case, tmp_path):
    argv, res = run_case(case, tmp_path / "case")
    assert violations(case, argv, res, tmp_path / "case") == [], (argv, res.err[-2000:])


#: cases also run as real processes (argparse exits, stdout/stderr as a user sees them)
SUBPROCESS = [("simulate", "--alpha", ("nan",)), ("sweep", "--config", ()),
              ("follow-path", "--omega-deg", ("1e300",)), ("calibrate", "--out", ()),
              ("optimise-gait", "--intervals", ("abc",)), ("mpc", "--horizon", ("1e300",))]


@pytest.mark.parametrize("command, option, tokens", [
    pytest.param(*c, marks=() if k < 2 else pytest.mark.slow, id=f"{c[0]}|{c[1]}")
    for k, c in enumerate(SUBPROCESS)])
def test_fuzzed_command_line_in_a_real_process(command, option, tokens, tmp_path):
    label = "|".join(tokens) or ("binary" if option == "--config" else "foreign-file")
    case = Case(command, option, label, tokens,
                config=b"\x00\x01\xff\xfe\x89PNG" if option == "--config" else None,
                setup="foreign" if option == "--out" else "")
    d = tmp_path / "case"
    d.mkdir()
    argv = _prepare(case, d)
    before = {p: _state(p) for p in _asked_outputs(case, argv)}
    env = dict(os.environ, SNAKEOCP_NO_COMPILE="1", XDG_CACHE_HOME=str(tmp_path / "cache"))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "snakeocp", *argv], capture_output=True,
                          text=True, env=env, timeout=TIME_LIMIT + 60, cwd=d)
    res = Outcome(proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0,
                  before=before)
    assert violations(case, argv, res, d) == [], (argv, proc.stderr[-2000:])
    assert proc.returncode in (1, 2), proc.stderr         # refused, or a run that failed


def test_the_table_covers_every_option_of_every_command():
    """Generated from the parsers: every option that takes a value is fuzzed, every
    command has its config and output cases, and the fast share touches every command."""
    sub = _parser()._snakeocp_sub.choices
    assert set(BASE) == set(sub)
    covered = {(c.command, c.option) for c in _CASES}
    for command, parser in sub.items():
        for a in _value_actions(parser):
            assert (command, a.option_strings[-1]) in covered
    fast = {c.command for c in _CASES if _fast(c)}
    assert fast == set(sub)
    assert len(_CASES) > 1000


def _main(argv=None):
    """Run the table (or the commands named in ``argv``) and print the violations."""
    import tempfile
    commands = (argv or sys.argv[1:]) or None
    n_bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["XDG_CACHE_HOME"] = os.path.join(tmp, "cache")
        cases = all_cases(commands)
        for k, case in enumerate(cases):
            d = Path(tmp) / f"case{k}"
            sys.__stderr__.write(f"{k} {case.id}\n")
            argv_, res = run_case(case, d)
            for line in violations(case, argv_, res, d):
                n_bad += 1
                print(f"{case.id}  [{res.seconds:.1f}s]  {line}", flush=True)
            if res.seconds > 5:
                print(f"{case.id}  slow: {res.seconds:.1f}s", flush=True)
        print(f"{len(cases)} cases, {n_bad} violations", flush=True)
    return 1 if n_bad else 0


if __name__ == "__main__":
    os.environ.setdefault("SNAKEOCP_NO_COMPILE", "1")
    sys.exit(_main())


# ------------------------------------------------------------------ damaged files (item 22)
_SWEEP_LINE = ["sweep", "--model", "control-oriented", "--grid", "omega_deg=60,90", "--set",
               "N=3", "--periods", "1", "--average-periods", "1", "--workers", "1"]


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    import json
    from snakeocp.cli import main
    path = tmp_path_factory.mktemp("store") / "good.jsonl"
    with contextlib.redirect_stderr(io.StringIO()):
        assert main([*_SWEEP_LINE, "--out", str(path)]) == 0
    lines = path.read_text().splitlines()
    return json.loads(lines[0]), json.loads(lines[1]), lines


def _damaged(kind, header, record, lines):
    import json
    if kind == "no-fingerprint":
        return [json.dumps({k: v for k, v in header.items() if k != "fingerprint"}),
                *lines[1:]]
    if kind == "record-5":
        return [lines[0], "5"]
    if kind == "no-index":
        return [lines[0], json.dumps({k: v for k, v in record.items() if k != "index"})]
    index = {"index-99": 99, "index--1": -1, "index-1.7": 1.7, "index-true": True}[kind]
    return [lines[0], json.dumps({**record, "index": index})]


@pytest.mark.parametrize("kind", ["index-99", "index--1", "index-1.7", "index-true",
                                  "no-index", "no-fingerprint", "record-5"])
def test_a_damaged_sweep_store_is_refused_naming_the_file(kind, good_store, tmp_path):
    from snakeocp.cli import main
    path = tmp_path / "s.jsonl"
    text = "\n".join(_damaged(kind, *good_store)) + "\n"
    path.write_text(text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main([*_SWEEP_LINE, "--out", str(path)])
    assert rc == 2, err.getvalue()
    assert str(path) in err.getvalue() and "damaged" in err.getvalue()
    assert path.read_text() == text                       # left as it was


@pytest.fixture(scope="module")
def good_data(tmp_path_factory):
    from snakeocp.calibration import gait_set, generate_data
    good = tmp_path_factory.mktemp("data") / "good.nc"
    generate_data(gait_set("small"), n_links=3, samples_per_period=4).to_netcdf(good)
    return good


@pytest.mark.parametrize("kind", ["text", "truncated", "no-heading"])
def test_damaged_calibration_data_is_refused_naming_the_file(kind, good_data, tmp_path):
    import xarray as xr

    from snakeocp.cli import main
    good = good_data
    bad = tmp_path / "bad.nc"
    if kind == "text":
        bad.write_text("time,heading\n0,0\n")
    elif kind == "truncated":
        bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    else:
        with xr.open_dataset(good, engine="scipy") as ds:
            ds.load().drop_vars("heading").to_netcdf(bad, engine="scipy")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["calibrate", "--data", str(bad), "--max-iter", "2", "--no-identifiability"])
    assert rc == 2, err.getvalue()
    assert str(bad) in err.getvalue() and "Traceback" not in err.getvalue()
