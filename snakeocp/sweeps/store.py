"""The incremental, labelled result file of a sweep (JSON lines).

Layout: the first line is a header ``{"snakeocp_sweep": 1, "fingerprint": ...,
"spec": {...}}``; every further line is one finished point ``{"index": i,
"point": {swept values}, "status": "ok" | "failed", "reason": ..., <metrics>,
"simulated_time": s, "wall_time": s}``. Lines are appended in the order points
finish, each flushed to the operating system as it is written, so a sweep
killed at any moment loses at most the points that were running; they are
fsync-ed to the disk at most once a second (and when the store closes), so an
operating-system crash or power cut loses at most the last second of points
(an fsync per point cost 2-5 ms, a tenth of a compiled point's time).
Opening the file again resumes: the header must match the spec (one of
:meth:`SweepSpec.fingerprints`, else a clear error), a half-written last line
is dropped, and only the points without a line are computed.

Non-finite numbers are written as ``null`` (JSON has no NaN) and read back as
NaN. Files of format 1 stored the mass-specific cost of transport [J/(kg m)]
under ``cost_of_transport``; their records are read with it renamed
``specific_cost_of_transport`` and ``cost_of_transport`` [J/m] computed from
the stored ``mean_power`` and ``mean_forward_velocity`` (the same numbers a new
run writes), so old files resume and load as new ones. :func:`results_dataset`
turns the records into a labelled
:class:`xarray.Dataset` whose dimensions are the grid axes (and ``sample`` for
random parameters).
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from pathlib import Path

import numpy as np

from .. import metrics
from .._json import to_jsonable
from .evaluate import METRIC_UNITS, METRICS
from .spec import SweepSpec

__all__ = ["SweepStore", "SweepLocked", "results_dataset", "results_table", "read_sweep",
           "lock_path"]

#: 1: ``cost_of_transport`` was mean |P| / (N m |U|) [J/(kg m)];
#: 2: that is ``specific_cost_of_transport``, ``cost_of_transport`` is P / |U| [J/m]
FORMAT_VERSION = 2
#: most seconds between two fsyncs of the store (every line is flushed at once)
SYNC_INTERVAL = 1.0


class SweepLocked(ValueError):
    """Another process holds the lock of a sweep file (it is writing it)."""


def lock_path(path) -> Path:
    """The lock file beside a sweep file: ``NAME.lock`` in the same folder.

    Args:
        path: the sweep's JSON-lines file.
    """
    path = Path(path)
    return path.with_name(path.name + ".lock")


def _upgrade(rec: dict) -> dict:
    """A record of either format with the metric names of the current one."""
    if "cost_of_transport" in rec and "specific_cost_of_transport" not in rec:
        rec["specific_cost_of_transport"] = rec["cost_of_transport"]
        U, P = rec.get("mean_forward_velocity"), rec.get("mean_power")
        rec["cost_of_transport"] = (None if U is None or P is None else
                                    to_jsonable(metrics.cost_of_transport(P, U)))
    return rec


def _parse(path, raw: bytes):
    """``(header, records, tail)`` of a sweep file's bytes.

    ``header`` is the decoded first line; ``records`` yields ``(line number,
    record)`` for each non-blank complete line after it, one at a time (a damaged
    line raises when it is reached); ``tail``, the piece after the last newline,
    is a half-written line and is not parsed.
    """
    lines = raw.split(b"\n")
    try:
        header = json.loads(lines[0])
    except json.JSONDecodeError:
        raise ValueError(f"{path} is not a snakeocp sweep file") from None

    def records():
        for k, line in enumerate(lines[1:-1], start=2):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                raise ValueError(f"{path}, line {k}: not a JSON record; the file is "
                                 "damaged") from None
            index = rec.get("index") if isinstance(rec, dict) else None
            if isinstance(index, bool) or not isinstance(index, int) \
                    or not isinstance(rec.get("point"), dict):
                raise ValueError(f"{path}, line {k}: not a sweep record (it needs an integer "
                                 f"'index' and a 'point'); the file is damaged")
            yield k, _upgrade(rec)

    return header, records(), lines[-1]


class SweepStore:
    """Append-only record of the finished points of one sweep.

    While open, the store holds an exclusive ``fcntl.flock`` on the lock file
    beside it (:func:`lock_path`), so two sweeps cannot write one file and
    compute the same points twice: a second store of the same file raises
    :class:`SweepLocked` at once. :meth:`close` (or leaving a ``with`` block,
    or the process ending) releases it.

    Args:
        path: the JSON-lines file; created with its header when missing.
        spec: the sweep; an existing file must hold the same sweep.
    """

    def __init__(self, path, spec: SweepSpec):
        self.path = Path(path)
        self.spec = spec
        self.records: dict[int, dict] = {}
        self._lock = None
        self._synced = time.monotonic()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._acquire()
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _acquire(self) -> None:
        fh = open(lock_path(self.path), "a")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise SweepLocked(f"{self.path} is locked: another sweep is writing it "
                              f"(lock file {lock_path(self.path)}); wait for it to "
                              "finish, or give another output file") from None
        self._lock = fh

    def close(self) -> None:
        """Sync the file to the disk and release the lock (the records stay readable)."""
        if self._lock is not None:
            try:
                with self.path.open("a") as fh:
                    os.fsync(fh.fileno())
            except OSError:
                pass
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def __del__(self):
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _open(self) -> None:
        if self.path.exists() and self.path.stat().st_size > 0:
            self._load()
        else:
            spec = self.spec
            header = {"snakeocp_sweep": FORMAT_VERSION, "fingerprint": spec.fingerprint(),
                      "n_points": spec.n_points, "spec": spec.to_dict()}
            with self.path.open("w") as fh:
                fh.write(json.dumps(header) + "\n")
                fh.flush()
                os.fsync(fh.fileno())

    def _load(self) -> None:
        raw = self.path.read_bytes()
        if b"\n" not in raw:
            raise ValueError(f"{self.path} is not a snakeocp sweep file (no header line)")
        # everything after the last newline is a half-written line: dropped below
        header, records, tail = _parse(self.path, raw)
        if not isinstance(header, dict) or "snakeocp_sweep" not in header:
            raise ValueError(f"{self.path} is not a snakeocp sweep file")
        if not isinstance(header.get("fingerprint"), str):
            raise ValueError(f"{self.path}: the header line has no fingerprint; the file is "
                             "damaged")
        if header["fingerprint"] not in self.spec.fingerprints():
            raise ValueError(
                f"{self.path} holds a different sweep (fingerprint {header['fingerprint']}, "
                f"this one {self.spec.fingerprint()}); give another output file to start "
                "a new sweep, or the same settings to resume this one")
        for k, rec in records:
            i = rec["index"]
            if not 0 <= i < self.spec.n_points:
                raise ValueError(f"{self.path}, line {k}: point index {i} outside the "
                                 f"sweep's [0, {self.spec.n_points}); the file is damaged")
            expected = self.spec.point(i)
            if rec["point"] != expected:
                raise ValueError(f"{self.path}, line {k}: point {i} holds {rec['point']} "
                                 f"but the sweep defines {expected}")
            self.records[i] = rec
        if tail:
            with self.path.open("r+b") as fh:
                fh.truncate(len(raw) - len(tail))

    def pending(self) -> list[int]:
        return [i for i in range(self.spec.n_points) if i not in self.records]

    def append(self, result: dict) -> dict:
        """Record one evaluated point (from :func:`evaluate_point`).

        Args:
            result: the dict :func:`~snakeocp.sweeps.evaluate_point` returned.
        """
        i = int(result["index"])
        rec = {"index": i, "point": self.spec.point(i)}
        rec.update({k: to_jsonable(v) for k, v in result.items() if k != "index"})
        with self.path.open("a") as fh:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            if time.monotonic() - self._synced >= SYNC_INTERVAL:
                os.fsync(fh.fileno())
                self._synced = time.monotonic()
        self.records[i] = rec
        return rec

    def dataset(self):
        return results_dataset(self.spec, self.records.values())


def read_sweep(path):
    """``(spec, records)`` of a sweep file, tolerating a half-written last line.

    Args:
        path: the JSON-lines result file.
    """
    path = Path(path)
    header, records, _ = _parse(path, path.read_bytes())
    try:
        spec = SweepSpec.from_dict(header["spec"])
    except (KeyError, TypeError):
        raise ValueError(f"{path} is not a snakeocp sweep file") from None
    return spec, {int(rec["index"]): rec for _, rec in records}


def results_dataset(spec: SweepSpec, records):
    """A labelled :class:`xarray.Dataset` of the records.

    Dimensions: the grid axes (coordinates: their values) and ``sample`` (with
    the random parameters as coordinates along it). Data: every metric, plus
    ``status`` ("ok", "failed", or "" for points not computed yet), ``reason``,
    ``simulated_time`` and ``wall_time``. Attributes: the spec as JSON and the
    units.

    Args:
        spec: the :class:`~snakeocp.sweeps.SweepSpec`.
        records: the finished points' records (any subset of the sweep).
    """
    import xarray as xr

    shape = spec.shape
    dims = list(spec.grid) + (["sample"] if spec.random else [])
    data = {k: np.full(shape, np.nan) for k in METRICS if k != "steady_state"}
    data["steady_state"] = np.zeros(shape, dtype=bool)
    data["simulated_time"] = np.full(shape, np.nan)
    data["wall_time"] = np.full(shape, np.nan)
    status = np.full(shape, "", dtype=object)
    reason = np.full(shape, "", dtype=object)
    for rec in records:
        idx = np.unravel_index(int(rec["index"]), shape)
        for k in data:
            v = rec.get(k)
            data[k][idx] = (bool(v) if k == "steady_state" else
                            (np.nan if v is None else float(v)))
        status[idx] = rec.get("status", "")
        reason[idx] = rec.get("reason", "") or ""
    coords = {name: (name, np.asarray(vals)) for name, vals in spec.grid.items()}
    if spec.random:
        coords["sample"] = ("sample", np.arange(spec.samples))
        for name in spec.random:
            coords[name] = ("sample", np.asarray(spec.values_of(name)))
    ds = xr.Dataset({k: (dims, v) for k, v in data.items()}, coords=coords)
    ds["status"] = (dims, status.astype(str))
    ds["reason"] = (dims, reason.astype(str))
    for k, unit in METRIC_UNITS.items():
        ds[k].attrs["units"] = unit
    ds["simulated_time"].attrs["units"] = "s"
    ds["wall_time"].attrs["units"] = "s"
    for name in spec.swept:
        ds[name].attrs["units"] = spec.unit(name)
    ds.attrs.update(model=spec.model, pattern=spec.pattern,
                    spec=json.dumps(spec.to_dict()), fingerprint=spec.fingerprint(),
                    n_points=spec.n_points, n_done=int((status != "").sum()))
    return ds


def results_table(ds):
    """One row per finished point of a results dataset (:func:`results_dataset`):
    the swept values (and ``sample``), ``status``, ``reason``, every metric,
    ``simulated_time`` and ``wall_time``, as a :class:`pandas.DataFrame` (units in
    ``table.attrs["units"]``). Points not computed yet are left out.

    Args:
        ds: the labelled results (``run.dataset``, or ``xarray.open_dataset`` of the
            ``--netcdf`` file).
    """
    table = ds.to_dataframe().reset_index()
    table = table[table["status"] != ""].reset_index(drop=True)
    table.attrs["units"] = {c: ds[c].attrs["units"] for c in table.columns
                            if c in ds.variables and "units" in ds[c].attrs}
    return table
