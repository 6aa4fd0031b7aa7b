"""Where the commands write: paths checked before any work, files written atomically.

Each command module may declare ``OUTPUTS``, a dict from an option's destination
(``"out"``) to an :class:`Output` saying what it names. :func:`check_outputs`
runs before the command (from :func:`snakeocp.cli.main`) and refuses, with exit 2
and a message naming the option:

- an empty path (``--out ''``), a folder where a file is wanted, or a suffix the
  command cannot write (``--out o.nc`` where only CSV is written);
- a folder that does not exist or cannot be written to (checked on the nearest
  existing folder when the command creates its folders itself);
- a path that is also an input of the run (``--params coef.toml --out coef.toml``), or
  that two outputs name (``--heatmap A=f.png --heatmap B=f.png``);
- an existing file, unless snakeocp wrote it (its ``<file>.settings.toml`` beside
  it says so) or ``--overwrite`` is given;
- a result whose settings file is the ``--config`` of this run when the command line
  changes a setting (the settings file, an input, would no longer describe it).

Results are written through :func:`atomic_write`: into a temporary file in the
same folder, moved over the asked name with :func:`os.replace` once complete, so
a crash or a full disk never leaves a truncated file under that name.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path

#: the image suffixes matplotlib writes without extra libraries
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff",
                  ".webp")

__all__ = ["IMAGE_SUFFIXES", "Output", "check_outputs", "atomic_write", "partial_path",
           "written_by_snakeocp"]

SETTINGS_HEADER = "# snakeocp resolved settings"
#: an output folder on a disk with less free space than this is refused up front
MIN_FREE_BYTES = 1 << 20


@dataclasses.dataclass(frozen=True)
class Output:
    """What an output option names.

    Args:
        suffixes: the suffixes the command writes (lower case, with the dot);
            empty: any.
        kind: ``"file"``; ``"dir"`` (a folder the command fills); ``"store"`` (a
            file the command appends to and resumes from, so an existing one is
            expected); ``"input-or-output"`` (read if it exists, else written).
        create_parents: the command creates missing folders itself.
        files: for a ``"dir"``, the names of the files the command writes in it (an
            existing one that snakeocp did not write is refused as a file would be).
    """

    suffixes: tuple[str, ...] = ()
    kind: str = "file"
    create_parents: bool = False
    files: tuple[str, ...] = ()


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def written_by_snakeocp(path, folder: bool = False) -> bool:
    """True if ``path`` has a snakeocp settings file beside it (so snakeocp wrote it).

    Args:
        path: the file (or, with ``folder``, the folder: its ``settings.toml``).
        folder: ``path`` is an output folder.
    """
    beside = (Path(path) / "settings.toml" if folder
              else Path(path).with_name(Path(path).name + ".settings.toml"))
    try:
        with beside.open() as fh:
            return fh.readline().startswith(SETTINGS_HEADER)
    except (OSError, UnicodeDecodeError):
        return False


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _writable_folder(path: Path, option: str, create: bool) -> None:
    folder = path.parent if str(path.parent) else Path(".")
    if create:
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
    if not folder.exists():
        raise ValueError(f"{option} {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: the folder {folder} is not writable")
    import shutil                     # here: a run without an output file never needs it

    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if free < MIN_FREE_BYTES:
        raise ValueError(f"{option} {path}: the disk holding {folder} is full "
                         f"({free} bytes free)")


def _input_paths(args, outputs: dict) -> list[tuple[str, Path]]:
    """(option, path) of every existing file named by an option that is not an output."""
    found = []
    for dest, val in vars(args).items():
        if dest in outputs and outputs[dest].kind in ("file", "dir"):
            continue                      # a store or an input-or-output is read too
        for v in val if isinstance(val, list) else [val]:
            if isinstance(v, (str, Path)) and str(v):
                for c in {str(v), str(v).rsplit("=", 1)[-1]}:
                    p = Path(c)
                    try:
                        if p.is_file():
                            found.append((_flag(dest), p))
                    except (OSError, ValueError):
                        pass
    return found


def check_outputs(args, outputs: dict, *, values: dict | None = None) -> None:
    """Refuse (ValueError naming the option) output paths the run could not write or
    must not write; see the module's description.

    Args:
        args: the parsed arguments (``overwrite`` is honoured if present).
        outputs: destination -> :class:`Output`.
        values: destination -> path(s) to check in place of ``getattr(args, dest)``
            (e.g. the files of ``--heatmap METRIC:X:Y=FILE``).
    """
    overwrite = bool(getattr(args, "overwrite", False))
    inputs = _input_paths(args, outputs)
    named: dict[str, str] = {}           # each output file of the run, and its option
    for dest, spec in outputs.items():
        option = _flag(dest)
        val = (values or {}).get(dest, getattr(args, dest, None))
        for v in val if isinstance(val, list) else [val]:
            if v is None:
                continue
            if not str(v).strip():
                raise ValueError(f"{option}: the path is empty")
            p = Path(v)
            key = os.path.realpath(p)
            if key in named:      # the later file would replace the earlier one
                raise ValueError(f"{option} {p}: also named by {named[key]}; give each "
                                 "output its own file")
            named[key] = option
            if spec.kind == "input-or-output" and p.is_file():
                continue
            if spec.kind == "dir":
                if p.exists() and not p.is_dir():
                    raise ValueError(f"{option} {p}: exists and is not a folder")
                target = p / "x"
                _writable_folder(target, option, True)
                if p.exists() and not os.access(p, os.W_OK | os.X_OK):
                    raise ValueError(f"{option} {p}: the folder is not writable")
                found = [p / f for f in spec.files if (p / f).exists()]
                if found and not (overwrite or written_by_snakeocp(p, folder=True)):
                    raise ValueError(f"{option} {p}: {found[0]} exists and snakeocp did not "
                                     "write it (no settings.toml in the folder); give "
                                     "--overwrite to replace it, or another folder")
                continue
            if p.is_dir():
                raise ValueError(f"{option} {p}: is a folder; give a file name")
            for other, q in inputs:
                if other != option and _same(p, q):
                    raise ValueError(f"{option} {p}: is also the input {other}; "
                                     "choose another name (inputs are never overwritten)")
            if spec.suffixes and p.suffix.lower() not in spec.suffixes:
                raise ValueError(f"{option} {p}: unknown suffix {p.suffix or '(none)'!r}; "
                                 f"this command writes {', '.join(spec.suffixes)}")
            _writable_folder(p, option, spec.create_parents)
            if p.exists() and spec.kind == "file":
                _check_rerun(args, outputs, option, p)
            if p.exists() and spec.kind != "store":
                if not os.access(p, os.W_OK):
                    raise ValueError(f"{option} {p}: the file is not writable")
                if not (overwrite or written_by_snakeocp(p)):
                    raise ValueError(f"{option} {p}: the file exists and snakeocp did not "
                                     "write it (no settings file beside it); give "
                                     "--overwrite to replace it, or another name")


#: options that change how a run reports, not what it computes
_PRESENTATION = {"json", "no_progress", "overwrite"}


def _check_rerun(args, outputs: dict, option: str, p: Path) -> None:
    """Refuse replacing ``p`` when its settings file is the ``--config`` this run reads
    and the command line changes a setting: the file is an input (never rewritten),
    so it would describe another run than the result beside it."""
    config = getattr(args, "config", None)
    changes = set(getattr(args, "config_changes", ())) - set(outputs) - _PRESENTATION
    if config and changes and _same(p.with_name(p.name + ".settings.toml"), Path(config)):
        raise ValueError(f"{option} {p}: its settings file {config} is this run's --config "
                         f"and the command line changes "
                         f"{', '.join(sorted(_flag(d) for d in changes))}: the result would "
                         f"no longer match its settings (an input, never rewritten); give "
                         f"another {option}")


@contextlib.contextmanager
def atomic_write(path):
    """Yield a temporary path in ``path``'s folder (same suffix, so writers that go
    by the suffix still work); on success it replaces ``path`` (:func:`os.replace`),
    on an exception it is removed and ``path`` is left as it was.

    Args:
        path: the file to write.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        if tmp.exists():
            os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def partial_path(path) -> Path:
    """Where a partial result of ``path`` goes: ``a.csv`` -> ``a.partial.csv``.

    Args:
        path: the asked output file.
    """
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")
