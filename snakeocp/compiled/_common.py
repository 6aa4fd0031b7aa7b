"""What every kind of cache entry shares: switches, folder, compiler, checksums, locks."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

FORMAT = 1                   # bump when the layout of an entry changes
STATE = {"enabled": None, "noticed": False}
#: what this process compiled or loaded: list of CompileReport
REPORTS: list["CompileReport"] = []


class CompileNotice(UserWarning):
    """Compiled code is not available; CasADi's virtual machine is used instead."""


@dataclass(frozen=True)
class CompileReport:
    """What :func:`compile_function` did for one Function.

    Attributes:
        name: the Function's name.
        action: ``"loaded"`` (from the cache), ``"compiled"``, ``"deferred"`` (an
            integrator's first use: VM now, compiled when asked again) or ``"vm"``
            (fallback).
        seconds: wall time spent (code generation + compilation, or loading).
        path: the shared library, or None for the fallback.
        reason: why the fallback was used (empty otherwise).
    """

    name: str
    action: str
    seconds: float
    path: str | None = None
    reason: str = ""


def enabled() -> bool:
    """Whether compilation is on: :func:`set_enabled`, else ``SNAKEOCP_NO_COMPILE``."""
    if STATE["enabled"] is not None:
        return bool(STATE["enabled"])
    return os.environ.get("SNAKEOCP_NO_COMPILE", "").strip().lower() in ("", "0", "false", "no")


def set_enabled(value: bool | None) -> None:
    """Switch compilation on or off for this process (None: back to the environment).

    Args:
        value: True, False, or None to follow ``SNAKEOCP_NO_COMPILE`` again.
    """
    STATE["enabled"] = None if value is None else bool(value)


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    env = os.environ.get("SNAKEOCP_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "snakeocp" / "compiled"


_COMPILERS: dict[tuple, str | None] = {}


def compiler() -> str | None:
    """Path of the C compiler to use, or None when there is none (looked up once
    per process for each ``SNAKEOCP_CC`` and ``PATH``: a run asks for every entry)."""
    name = os.environ.get("SNAKEOCP_CC")
    where = (name, os.environ.get("PATH"))
    if where not in _COMPILERS:
        _COMPILERS[where] = _which(name) if name else _which("gcc") or _which("cc")
    return _COMPILERS[where]


def _which(name: str) -> str | None:
    """``shutil.which(name)`` without importing ``shutil`` on POSIX (2 ms a run)."""
    if os.name != "posix":
        import shutil
        return shutil.which(name)

    def runnable(path: str) -> bool:
        return os.path.isfile(path) and os.access(path, os.X_OK)

    if os.sep in name:
        return name if runnable(name) else None
    path = os.environ.get("PATH")
    if path is None:
        try:
            path = os.confstr("CS_PATH")
        except (AttributeError, ValueError):
            path = os.defpath
    for folder in path.split(os.pathsep) if path else ():
        path = os.path.join(folder, name)
        if runnable(path):
            return path
    return None


def eager() -> bool:
    """``SNAKEOCP_COMPILE_EAGER=1``: compile integrators on their first use."""
    return os.environ.get("SNAKEOCP_COMPILE_EAGER", "").strip().lower() in ("1", "true", "yes")


def compiler_flags() -> tuple[str, ...]:
    return tuple(os.environ.get("SNAKEOCP_CFLAGS", "-O1").split())


_COMPILER_IDS: dict[str, str] = {}


def compiler_id(cc: str) -> str:
    """What identifies the compiler in a cache key: its path, the file it resolves
    to, that file's size and modification time (an upgrade changes them). Not
    ``cc --version``: a process start costs 5-10 ms in every run that loads an entry."""
    if cc not in _COMPILER_IDS:
        real = os.path.realpath(cc)
        try:
            st = os.stat(real)
            stamp = f"{st.st_size} {st.st_mtime_ns}"
        except OSError:
            stamp = "?"
        _COMPILER_IDS[cc] = f"{cc} -> {real} {stamp}"
    return _COMPILER_IDS[cc]


def c_source(f: ca.Function, with_jacobian: bool) -> str:
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    cg.add(f)
    if with_jacobian:
        cg.add(f.jacobian())          # named jac_<name>: ca.external finds it
    return cg.dump()


def sha256(data: bytes = b""):
    """A SHA-256 hash object, as ``hashlib.sha256(data)`` (the same digests): CPython's
    own implementation where it is there (``_sha2``, ``_sha256`` before Python 3.12),
    which loads in 0.2 ms, where importing :mod:`hashlib` loads OpenSSL's libcrypto
    (3-7 ms of every process that looks a cache entry up).

    Args:
        data: the first bytes to hash.
    """
    return _sha256_implementation()(data)


@functools.lru_cache(maxsize=None)
def _sha256_implementation():
    """The SHA-256 constructor, looked up once: an import that fails is not cached by
    Python, so trying ``_sha2`` on every call searched ``sys.path`` again each time
    (12 look-ups, about 1 ms, in one warm Fig. 5 run on Python 3.11)."""
    try:
        from _sha2 import sha256 as implementation          # Python >= 3.12
    except ImportError:
        try:
            from _sha256 import sha256 as implementation    # Python <= 3.11
        except ImportError:
            from hashlib import sha256 as implementation
    return implementation


def sha256_file(path: Path) -> str:
    h = sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: entries found whole in this process, with the (size, mtime, inode) of their two
#: files then: the same library, asked for again (an integrator's DAE once per
#: output grid), is not read and hashed again. Its code is loaded in the process
#: already (dlopen gives the loaded copy for the same file); a file replaced or
#: rewritten since has other stamps and is checked in full
_WHOLE: dict[tuple, tuple] = {}


def _stamps(*paths: Path) -> tuple:
    return tuple((st.st_size, st.st_mtime_ns, st.st_ino) for st in map(os.stat, paths))


def entry_ok(lib: Path, meta: Path, key: str) -> bool:
    """True when the entry is complete and its library is the one recorded."""
    try:
        stamps = _stamps(lib, meta)
        if _WHOLE.get((str(lib), key)) == stamps:
            return True
        info = json.loads(meta.read_text())
        ok = (info.get("key") == key and info.get("format") == FORMAT
              and lib.is_file() and info.get("sha256") == sha256_file(lib))
    except (OSError, ValueError, AttributeError):
        return False
    if ok:
        _WHOLE[(str(lib), key)] = stamps
    return ok


@contextlib.contextmanager
def locked(path: Path):
    """An exclusive lock on ``path`` (fcntl where there is one, else none)."""
    try:
        import fcntl
    except ImportError:          # pragma: no cover - not on POSIX
        yield
        return
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build_library(src: str, cc: str, flags, folder: Path, lib: Path, meta: Path, key: str,
           info: dict) -> None:
    """Compile ``src`` into ``lib`` and write ``meta``, both atomically."""
    import subprocess
    import tempfile
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
        c_file, so_file = Path(tmp) / "f.c", Path(tmp) / "f.so"
        c_file.write_text(src)
        cmd = [cc, "-shared", "-fPIC", *flags, "-o", str(so_file), str(c_file), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{Path(cc).name} failed: {res.stderr.strip()[-400:]}")
        os.replace(so_file, lib)
        record = {**info, "key": key, "format": FORMAT, "sha256": sha256_file(lib),
                  "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        meta_tmp = Path(tmp) / "f.json"
        meta_tmp.write_text(json.dumps(record, indent=1))
        os.replace(meta_tmp, meta)


def write_record(path: Path, text: str) -> None:
    """Write a small cache record atomically (a read-only cache: skipped, so it is
    made again next time).

    Args:
        path: the record's file.
        text: its contents.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError:
        pass


def fallback(f: ca.Function, reason: str, t0: float) -> ca.Function:
    fallback_notice(reason, f.name(), t0)
    return f


def fallback_notice(reason: str, name: str, t0: float) -> None:
    REPORTS.append(CompileReport(name, "vm", time.perf_counter() - t0, None, reason))
    if not STATE["noticed"]:
        STATE["noticed"] = True
        warnings.warn(f"snakeocp: compiled models are not used ({reason}); CasADi's "
                      "virtual machine evaluates them instead (same results, slower)",
                      CompileNotice, stacklevel=4)


_KEYS: dict[tuple[str, str], str] = {}


def entry_key(info: str, identity: str) -> str:
    """The cache key of an entry: SHA-256 of its record ``info`` (JSON) and the
    ``identity`` of what it is built from, computed once per process (an
    integrator's DAE is asked for once per output grid, and its identity is the
    serialised graph, half a megabyte to hash).

    Args:
        info: the entry's record as sorted JSON.
        identity: what determines the source.
    """
    key = _KEYS.get((info, identity))
    if key is None:
        if len(_KEYS) >= 32:          # identities are big strings: keep a few
            _KEYS.clear()
        key = _KEYS[(info, identity)] = sha256(
            (info + "\n" + identity).encode()).hexdigest()[:32]
    return key


def cached_library(name: str, identity: str, source, extra: dict, folder, *,
                   build: bool = True):
    """``(path, "loaded" | "compiled")`` of the cache entry ``name-KEY.so`` (built
    from ``source()`` when missing or damaged), or ``(None, "vm")`` after a notice.
    A source over :data:`snakeocp.compiled.background.BIG_SOURCE` bytes is built
    at -O0 first and the asked flags in the background (that module says why).

    Args:
        name: the entry's name (file name prefix).
        identity: what determines the source (the cache key hashes it with the
            CasADi version, the compiler, its flags, the machine and ``extra``).
        source: ``source()`` returns the C source; called only to build the entry.
        extra: more JSON data for the key and the entry's record.
        folder: cache folder (None: :func:`cache_dir`).
        build: False: do not build a missing entry, return ``(None, "missing")``.
    """
    t0 = time.perf_counter()
    cc = compiler()
    if cc is None:
        fallback_notice("no C compiler found (set SNAKEOCP_CC)", name, t0)
        return None, "vm"
    flags = compiler_flags()
    folder = Path(folder) if folder is not None else cache_dir()

    def entry(fl):
        info = {"function": name, "casadi": ca.__version__, "compiler": compiler_id(cc),
                "flags": list(fl), "machine": platform.machine(), "platform": sys.platform,
                **extra}
        key = entry_key(json.dumps(info, sort_keys=True), identity)
        return info, key, folder / f"{name}-{key}.so", folder / f"{name}-{key}.json"

    info, key, lib, meta = entry(flags)
    if entry_ok(lib, meta, key):          # the warm path: nothing else to look at
        return lib, "loaded"
    from .background import (BIG_SOURCE, QUICK_FLAGS, background_enabled,
                             start_background_build, try_lock)
    stem = lib.stem
    # a large source is built at -O0 first, the asked flags in the background
    quick = entry(QUICK_FLAGS) if background_enabled() and flags != QUICK_FLAGS else None
    action = "loaded"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if entry_ok(lib, meta, key):
            return lib, action
        if quick is not None and entry_ok(quick[2], quick[3], quick[1]):
            with try_lock(folder / f"{stem}.lock") as free:
                if free and not entry_ok(lib, meta, key):     # no build under way
                    start_background_build(source(), cc, flags, folder, lib, meta, key, info)
            return quick[2], action
        if not build:
            return None, "missing"
        with locked(folder / f"{stem}.lock"):
            if not entry_ok(lib, meta, key):      # another process may have built it
                src = source()
                action = "compiled"
                if quick is not None and len(src) > BIG_SOURCE:
                    build_library(src, cc, QUICK_FLAGS, folder, quick[2], quick[3], quick[1],
                                  quick[0])
                    start_background_build(src, cc, flags, folder, lib, meta, key, info)
                    return quick[2], action
                build_library(src, cc, flags, folder, lib, meta, key, info)
    except (OSError, RuntimeError) as err:
        fallback_notice(f"building {stem} failed: {err}", name, t0)
        return None, "vm"
    return lib, action
