"""Symbolic graphs (a model's Functions) serialised into the cache."""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import casadi as ca

from ._common import cache_dir, enabled, sha256

__all__ = ["DeferredFunction", "graph_digest", "load_or_build", "package_fingerprint"]


class DeferredFunction:
    """A serialised CasADi Function of a stored graph, deserialised by :meth:`load`
    (what :func:`load_or_build` returns for the names in its ``lazy``).

    Args:
        text: the Function's serialisation (text, or its ASCII bytes), or a callable
            that reads it (raising OSError or ValueError when it cannot: a file gone,
            a body that fails its checksum).
        recover: called when ``text`` cannot be read, returns the Function built
            anew (None: the error is raised).
    """

    def __init__(self, text, recover=None):
        self.text, self.recover = text, recover

    def load(self) -> ca.Function:
        try:
            text = self.text() if callable(self.text) else self.text
        except (OSError, ValueError):
            if self.recover is None:
                raise
            return self.recover()
        return ca.Function.deserialize(text if isinstance(text, str) else text.decode())


_FINGERPRINT: list[str] = []


def package_fingerprint() -> str:
    """SHA-256 of the name, size and modification time (ns) of every source file of
    the installed snakeocp package (and the CasADi version): a stored graph is
    reused only by the code that built it, and a process does not read the whole
    package to find out (stat is 5x cheaper than reading and hashing it)."""
    if not _FINGERPRINT:
        root = Path(__file__).resolve().parent.parent       # the snakeocp package
        h = sha256(ca.__version__.encode())
        for rel, size, mtime in sorted(_source_stamps(str(root), "")):
            h.update(f"{rel}\0{size}\0{mtime}\n".encode())
        _FINGERPRINT.append(h.hexdigest())
    return _FINGERPRINT[0]


def _source_stamps(folder: str, prefix: str) -> list[tuple[str, int, int]]:
    """``(path relative to the package, size, mtime_ns)`` of every ``.py`` file under
    ``folder`` (symbolic links to folders not followed), with ``os.scandir``, whose
    entries carry what a stat needs: 5x cheaper than ``Path.rglob`` and ``stat``."""
    out = []
    with os.scandir(folder) as entries:
        for entry in entries:
            rel = prefix + entry.name
            if entry.is_dir(follow_symlinks=False):
                out.extend(_source_stamps(entry.path, rel + "/"))
            elif entry.name.endswith(".py"):
                st = entry.stat()
                out.append((rel, st.st_size, st.st_mtime_ns))
    return out


def graph_digest(key: dict) -> str:
    """The digest that names the stored graph of ``key`` (see :func:`load_or_build`):
    it covers ``key``, the package's source and CasADi's version, so it also
    identifies any Function this code derives from that graph.

    Args:
        key: JSON-serialisable description of what is built.
    """
    return sha256(json.dumps({"key": key, "source": package_fingerprint()},
                                     sort_keys=True, default=str).encode()).hexdigest()[:32]


def load_or_build(tag: str, key: dict, build, *, folder: str | os.PathLike | None = None,
                  lazy: tuple = ()):
    """CasADi Functions and JSON data built once per source version, then read back.

    Building the symbolic graph of a model takes far longer than reading it
    (0.7 s against 0.08 s for the complex model with ten links), so the result
    of ``build()`` is serialised into the cache, keyed by ``tag``, ``key`` and
    :func:`package_fingerprint`, and later calls deserialise it. A damaged file
    is rebuilt; with caching switched off (:func:`enabled`) ``build()`` is called.

    Args:
        tag: a short name for the entry (file name prefix).
        key: JSON-serialisable description of what is built (name, sizes, options).
        build: ``() -> (functions, data)`` with ``functions`` a dict of CasADi
            Functions and ``data`` a JSON-serialisable dict.
        folder: cache folder (default :func:`cache_dir`).
        lazy: names of Functions that, read from the cache, are returned as
            :class:`DeferredFunction`: neither read from the file nor deserialised
            until used (deserialising the complex model's ``ode`` alone takes 16 ms,
            and a simulation does not use it); one whose body then fails its
            checksum, or whose file is gone, is built anew with the whole graph,
            which is stored again.

    Returns:
        ``(functions, data)`` as ``build`` returns them.
    """
    if not enabled():
        return build()
    digest = graph_digest(key)
    folder = Path(folder) if folder is not None else cache_dir()
    path = folder / f"{tag}-{digest}.graph"
    made: list = []

    def rebuilt() -> tuple[dict, dict]:         # built and stored once per call
        if not made:
            made.append(build())
            try:
                folder.mkdir(parents=True, exist_ok=True)
                _write_graph(path, digest, tag, *made[0])
            except OSError:
                pass            # a read-only cache: the graph is simply not kept
        return made[0]

    try:
        return _read_graph(path, digest, lazy, lambda name: rebuilt()[0][name])
    except (OSError, ValueError, KeyError, RuntimeError, TypeError, AttributeError,
            UnicodeDecodeError):
        pass
    return rebuilt()


#: the first line of a stored graph (bump the number when the layout changes)
_MAGIC = b"snakeocp graph 3\n"


def _write_graph(path: Path, digest: str, tag: str, fns: dict, data: dict) -> None:
    """Write a stored graph atomically: :data:`_MAGIC`, one line of JSON (``digest``,
    ``tag``, ``data``, where each Function's serialisation lies in the body with its
    CRC-32, and the body's size), then the serialisations one after the other. A
    reader parses the one short line and reads only the Functions it deserialises
    (JSON-parsing the 2.8 MB of the complex model's serialisations took 8 ms,
    reading them 2 ms); the checksums let it refuse a damaged body without
    deserialising it."""
    import tempfile

    import zlib

    bodies = {k: f.serialize().encode() for k, f in fns.items()}
    where, start = {}, 0
    for k, b in bodies.items():
        where[k] = [start, len(b), zlib.crc32(b)]
        start += len(b)
    head = json.dumps({"digest": digest, "tag": tag, "data": data, "functions": where,
                       "size": start}).encode()
    with tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=".graph-",
                                     delete=False) as fh:
        fh.write(_MAGIC + head + b"\n" + b"".join(bodies.values()))
    os.replace(fh.name, path)


def _read_graph(path: Path, digest: str, lazy: tuple, recover) -> tuple[dict, dict]:
    """``(functions, data)`` of a file of :func:`_write_graph`; a ValueError (or the
    error of a read or a deserialisation) for one that is not complete and whole.
    Only the head is read for the Functions in ``lazy``: each one's body is read and
    checked against its CRC-32 when it is loaded (``recover(name)`` builds it anew
    where that fails); the others' bodies are checked before any is deserialised."""
    with open(path, "rb") as fh:
        if fh.readline() != _MAGIC:
            raise ValueError(f"{path.name}: not a stored graph")
        record = json.loads(fh.readline())
        body = fh.tell()
        if (record.get("digest") != digest
                or os.fstat(fh.fileno()).st_size - body != record["size"]):
            raise ValueError(f"{path.name}: another graph or an incomplete file")
        texts = {k: _read_body(fh, path, k, body + start, size, crc)
                 for k, (start, size, crc) in record["functions"].items() if k not in lazy}
    fns = {k: ca.Function.deserialize(text.decode()) for k, text in texts.items()}
    for k, (start, size, crc) in record["functions"].items():
        if k in lazy:
            fns[k] = DeferredFunction(functools.partial(_read_body, None, path, k,
                                                        body + start, size, crc),
                                      functools.partial(recover, k))
    return fns, record["data"]


def _read_body(fh, path: Path, name: str, offset: int, size: int, crc: int) -> bytes:
    """The serialisation of ``name`` at ``offset`` in the open ``fh`` (None: opened
    here), checked against its CRC-32 (a ValueError where it fails)."""
    import zlib

    if fh is None:
        with open(path, "rb") as fh:
            return _read_body(fh, path, name, offset, size, crc)
    fh.seek(offset)
    text = fh.read(size)
    if len(text) != size or zlib.crc32(text) != crc:
        raise ValueError(f"{path.name}: the serialisation of {name!r} is damaged")
    return text
