"""Symbolic graphs (a model's Functions) serialised into the cache."""

from __future__ import annotations

import json
import os
from pathlib import Path

import casadi as ca

from ._common import cache_dir, enabled, sha256

__all__ = ["DeferredFunction", "graph_digest", "load_or_build", "package_fingerprint"]


class DeferredFunction:
    """A serialised CasADi Function read from the cache, deserialised by :meth:`load`
    (what :func:`load_or_build` returns for the names in its ``lazy``).

    Args:
        text: the Function's serialisation (text, or its ASCII bytes).
    """

    def __init__(self, text: str | bytes):
        self.text = text

    def load(self) -> ca.Function:
        text = self.text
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
            :class:`DeferredFunction` (deserialising the complex model's ``ode``
            alone takes 16 ms, and a simulation does not use it).

    Returns:
        ``(functions, data)`` as ``build`` returns them.
    """
    if not enabled():
        return build()
    digest = graph_digest(key)
    folder = Path(folder) if folder is not None else cache_dir()
    path = folder / f"{tag}-{digest}.graph"
    try:
        return _read_graph(path, digest, lazy)
    except (OSError, ValueError, KeyError, RuntimeError, TypeError, AttributeError,
            UnicodeDecodeError):
        pass
    fns, data = build()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _write_graph(path, digest, tag, fns, data)
    except OSError:
        pass                    # a read-only cache: the graph is simply not kept
    return fns, data


#: the first line of a stored graph (bump the number when the layout changes)
_MAGIC = b"snakeocp graph 3\n"


def _write_graph(path: Path, digest: str, tag: str, fns: dict, data: dict) -> None:
    """Write a stored graph atomically: :data:`_MAGIC`, one line of JSON (``digest``,
    ``tag``, ``data``, where each Function's serialisation lies in the body with its
    CRC-32, and the body's size), then the serialisations one after the other. A
    reader parses the one short line and decodes only the Functions it deserialises
    (JSON-parsing the 2.8 MB of the complex model's serialisations took 8 ms); the
    checksums let it refuse a damaged body without deserialising it (0.8 ms for
    the complex model's, against 10 ms to deserialise the four a simulation used)."""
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


def _read_graph(path: Path, digest: str, lazy: tuple) -> tuple[dict, dict]:
    """``(functions, data)`` of a file of :func:`_write_graph`; a ValueError (or the
    error of a read or a deserialisation) for one that is not complete and whole:
    every body is checked against its CRC-32, deferred or not, so a damaged graph
    is rebuilt before any of it is used."""
    import zlib

    raw = path.read_bytes()
    if not raw.startswith(_MAGIC):
        raise ValueError(f"{path.name}: not a stored graph")
    end = raw.index(b"\n", len(_MAGIC))
    record = json.loads(raw[len(_MAGIC):end])
    body = end + 1
    if record.get("digest") != digest or len(raw) - body != record["size"]:
        raise ValueError(f"{path.name}: another graph or an incomplete file")
    texts = {}
    for k, (start, size, crc) in record["functions"].items():
        texts[k] = raw[body + start:body + start + size]
        if zlib.crc32(texts[k]) != crc:
            raise ValueError(f"{path.name}: the serialisation of {k!r} is damaged")
    fns = {}
    for k, text in texts.items():
        fns[k] = DeferredFunction(text) if k in lazy else ca.Function.deserialize(text.decode())
    return fns, record["data"]
