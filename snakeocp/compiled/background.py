"""Large generated sources: a quick -O0 library now, the optimised one in the background.

gcc's time on CasADi's generated C grows faster than the file: the 8.2 MB of
fatrop's MPC solver (``snakeocp mpc --nlp-solver fatrop``) take about 160 s
at -O1 but 15 s of CPU at -O0. A source over :data:`BIG_SOURCE` bytes is
therefore built at -O0 first (its own cache entry, keyed with ``-O0``) and
used at once, and a detached process builds the entry with the asked flags
under the entry's lock; the next process that asks loads that one. Until then
the quick entry is loaded (and the background build started again when no
process holds the lock, e.g. after a failed build). The quick library
computes the same functions from the same source, only slower.

``SNAKEOCP_COMPILE_BACKGROUND=0`` builds every entry with the asked flags at
once, as for small sources.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from pathlib import Path

__all__ = ["BIG_SOURCE", "QUICK_FLAGS", "background_enabled", "start_background_build",
           "try_lock"]

#: sources above this many bytes are built quick first (the MPC's fatrop and
#: IPOPT solvers; integrator DAEs and output functions are far smaller)
BIG_SOURCE = 4_000_000
#: flags of the quick build
QUICK_FLAGS = ("-O0",)

_CHILD = """
import json, sys
from pathlib import Path
from snakeocp.compiled._common import build_library, entry_ok, locked
a = json.loads(sys.argv[1])
src = Path(a["source"])
try:
    with locked(Path(a["lock"])):
        if not entry_ok(Path(a["lib"]), Path(a["meta"]), a["key"]):
            build_library(src.read_text(), a["cc"], a["flags"], Path(a["folder"]),
                          Path(a["lib"]), Path(a["meta"]), a["key"], a["info"])
finally:
    src.unlink(missing_ok=True)
"""


def background_enabled() -> bool:
    """False when ``SNAKEOCP_COMPILE_BACKGROUND`` is 0, false or no."""
    value = os.environ.get("SNAKEOCP_COMPILE_BACKGROUND", "").strip().lower()
    return value not in ("0", "false", "no")


@contextlib.contextmanager
def try_lock(path: Path):
    """Yield True holding an exclusive lock on ``path`` if it is free, else False.

    Args:
        path: the lock file.
    """
    import fcntl
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def start_background_build(src: str, cc: str, flags, folder: Path, lib: Path, meta: Path,
                           key: str, info: dict) -> None:
    """Start a detached process that builds the entry ``lib``/``meta`` from ``src``
    under the entry's lock (it waits for the caller to release it).

    Args:
        src: the C source.
        cc: the compiler.
        flags: the flags of the entry.
        folder: the cache folder.
        lib, meta: the entry's library and record.
        key: the entry's key.
        info: the entry's record data.
    """
    src_file = folder / f".{lib.stem}.c"
    tmp = src_file.with_suffix(".c.tmp")
    tmp.write_text(src)
    os.replace(tmp, src_file)
    import subprocess                 # here: a run that loads its entries never needs it

    args = {"source": str(src_file), "lock": str(lib.with_suffix(".lock")), "cc": cc,
            "flags": list(flags), "folder": str(folder), "lib": str(lib), "meta": str(meta),
            "key": key, "info": info}
    subprocess.Popen([sys.executable, "-c", _CHILD, json.dumps(args)],
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True,
                     cwd=str(folder), env={**os.environ, "PYTHONPATH": _package_root()})


def _package_root() -> str:
    """The folder that holds the snakeocp package, first on the child's path."""
    root = str(Path(__file__).resolve().parent.parent.parent)
    rest = os.environ.get("PYTHONPATH", "")
    return root + (os.pathsep + rest if rest else "")
