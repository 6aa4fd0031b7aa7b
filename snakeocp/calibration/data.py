"""Calibration data: reference runs for a set of gaits, saved to labelled netCDF.

A *gait set* is a list of :class:`GaitSpec`: the pattern (lateral undulation or
eel-like motion), the amplitude in the complex model's unit (rad), omega, beta,
and a turning schedule like the paper's (``phi_0 = +alpha/6``, later
``-alpha/6``). Every time in a spec is a whole number of gait periods so that
the fit's sample grid (``samples_per_period`` samples per period) falls on the
switching times of the offset.

:func:`generate_data` simulates the reference model (the complex model, or the
control-oriented model itself for a recovery test) for each spec and keeps the
outputs the fit compares: CM position and velocity (global frame) and the
orientation. :class:`CalibrationData` writes and reads them as one netCDF file
(xarray, scipy engine), so a fit can be rerun without resimulating.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..gaits import Gait, JointPD, OffsetSchedule, PATTERNS
from ..models import make_model
from ..params import canonical_model_name, paper_params
from ..simulate import simulate
from ..status import SolveInterrupted
from .parameterisation import PAPER_AMPLITUDE_MAP, joint_amplitude
from .._repr import compact_repr

__all__ = ["GaitSpec", "GaitRun", "CalibrationData", "gait_set", "GAIT_SETS",
           "generate_data", "PAPER_AMPLITUDE_MAP"]

ROLES = ("train", "test")


@dataclass(frozen=True)
class GaitSpec:
    """One gait of a calibration set.

    Attributes:
        name: a label (unique in the set).
        pattern: ``"lateral"`` or ``"eel"``.
        amplitude: alpha of the complex model [rad].
        frequency: omega [rad/s].
        phase_shift: beta [rad].
        periods: horizon in gait periods (the run is ``[0, periods * T]``).
        turns: ``((start, end, fraction), ...)``: ``phi_0 = fraction * alpha`` for
            t in ``[start T, end T)``; start and end in periods.
        velocity_window: window for the mean forward velocity, in periods.
        role: ``"train"`` (used in the fit) or ``"test"`` (held out).
        kp, kd: gains of the PD law (41).
    """

    name: str
    pattern: str
    amplitude: float
    frequency: float = math.radians(120.0)
    phase_shift: float = math.radians(40.0)
    periods: int = 24
    turns: tuple[tuple[float, float, float], ...] = ((10, 13, 1 / 6), (16, 19, -1 / 6))
    velocity_window: tuple[float, float] = (4.0, 10.0)
    role: str = "train"
    kp: float = 200.0
    kd: float = 50.0

    def __post_init__(self):
        if self.pattern not in PATTERNS:
            raise ValueError(f"gait {self.name!r}: pattern must be one of {PATTERNS}, "
                             f"got {self.pattern!r}")
        if self.role not in ROLES:
            raise ValueError(f"gait {self.name!r}: role must be one of {ROLES}, got {self.role!r}")
        if not (math.isfinite(self.amplitude) and self.amplitude > 0):
            raise ValueError(f"gait {self.name!r}: amplitude must be > 0 rad, got {self.amplitude}")
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise ValueError(f"gait {self.name!r}: frequency must be > 0 rad/s, "
                             f"got {self.frequency}")
        if int(self.periods) != self.periods or self.periods < 2:
            raise ValueError(f"gait {self.name!r}: periods must be an integer >= 2, "
                             f"got {self.periods}")
        a, b = self.velocity_window
        if not 0 <= a < b <= self.periods:
            raise ValueError(f"gait {self.name!r}: velocity_window must lie in "
                             f"[0, {self.periods}] periods, got {self.velocity_window}")
        object.__setattr__(self, "turns", tuple(tuple(float(z) for z in iv) for iv in self.turns))
        for a, b, _ in self.turns:
            if not 0 <= a < b <= self.periods:
                raise ValueError(f"gait {self.name!r}: turn [{a}, {b}] must lie in "
                                 f"[0, {self.periods}] periods")

    @property
    def period(self) -> float:
        return 2 * math.pi / self.frequency

    @property
    def t_final(self) -> float:
        return self.periods * self.period

    def offset(self, amplitude: float | None = None) -> OffsetSchedule:
        """The offset schedule for joint amplitude ``amplitude``.

        Args:
            amplitude: the joint amplitude the offsets are fractions of (default
                alpha, rad; a control-oriented run gives its mapped amplitude, m).
        """
        a = self.amplitude if amplitude is None else amplitude
        T = self.period
        return OffsetSchedule(tuple((s * T, e * T, f * a) for s, e, f in self.turns))

    def gait(self, amplitude: float | None = None) -> Gait:
        """The gait with joint amplitude ``amplitude`` and its offsets.

        Args:
            amplitude: the joint amplitude (default alpha, rad).
        """
        a = self.amplitude if amplitude is None else amplitude
        return Gait(self.pattern, a, self.frequency, self.phase_shift, self.offset(a))

    @property
    def controller(self) -> JointPD:
        return JointPD(self.kp, self.kd, "acceleration")

    def timepts(self, samples_per_period: int) -> np.ndarray:
        """The sample grid of the run, from 0 to ``periods`` gait periods [s].

        Args:
            samples_per_period: samples per gait period.
        """
        return np.arange(self.periods * samples_per_period + 1) * (
            self.period / samples_per_period)

    def to_dict(self) -> dict:
        return {"name": self.name, "pattern": self.pattern, "amplitude": self.amplitude,
                "frequency": self.frequency, "phase_shift": self.phase_shift,
                "periods": self.periods, "turns": [list(t) for t in self.turns],
                "velocity_window": list(self.velocity_window), "role": self.role,
                "kp": self.kp, "kd": self.kd}

    @classmethod
    def from_dict(cls, d: dict) -> "GaitSpec":
        """The spec written by :meth:`to_dict`.

        Args:
            d: the dict (lists for ``turns`` and ``velocity_window`` are accepted).
        """
        d = dict(d)
        d["turns"] = tuple(tuple(t) for t in d.get("turns", ()))
        d["velocity_window"] = tuple(d.get("velocity_window", (4.0, 10.0)))
        return cls(**d)


def _deg(x):
    return math.radians(x)


def _set_default():
    """Train on a spread of amplitude, frequency and phase shift for both patterns;
    hold out the paper's Fig. 5/6 gaits and one more gait of each pattern."""
    specs = []
    train = [(10, 120, 40), (20, 120, 40), (14, 90, 30), (14, 150, 50), (17, 100, 50)]
    for pattern in PATTERNS:
        for a, w, b in train:
            specs.append(GaitSpec(f"{pattern}-a{a}-w{w}-b{b}", pattern, _deg(a), _deg(w), _deg(b)))
        specs.append(GaitSpec(f"{pattern}-paper", pattern, _deg(13.9), _deg(120), _deg(40),
                              role="test"))
        specs.append(GaitSpec(f"{pattern}-a25-w135-b35", pattern, _deg(25), _deg(135),
                              _deg(35), role="test"))
    return specs


def _set_small():
    """Two short training gaits and two held-out gaits (tests, quick looks)."""
    kw = dict(periods=8, turns=((4, 6, 1 / 6),), velocity_window=(2.0, 4.0))
    return [GaitSpec("lateral-a20", "lateral", _deg(20), **kw),
            GaitSpec("eel-a20", "eel", _deg(20), **kw),
            GaitSpec("lateral-paper", "lateral", _deg(13.9), role="test", **kw),
            GaitSpec("eel-paper", "eel", _deg(13.9), role="test", **kw)]


def _one_pattern(pattern):
    return lambda: [s for s in _set_default() if s.pattern == pattern]


GAIT_SETS: dict[str, Callable[[], list[GaitSpec]]] = {
    "default": _set_default,
    "lateral": _one_pattern("lateral"),
    "eel": _one_pattern("eel"),
    "small": _set_small,
}


def gait_set(name: str) -> list[GaitSpec]:
    """A named gait set.

    Args:
        name: one of :data:`GAIT_SETS`.
    """
    if name not in GAIT_SETS:
        raise ValueError(f"gait set must be one of {sorted(GAIT_SETS)}, got {name!r}")
    return GAIT_SETS[name]()


@dataclass(frozen=True, eq=False)
class GaitRun:
    """The reference outputs of one gait on the sample grid.

    Attributes:
        spec: the gait.
        t: sample times [s], (K,).
        cm_position: CM position, global frame [m], (K, 2).
        cm_velocity: CM velocity, global frame [m/s], (K, 2).
        heading: orientation [rad] (the complex model's mean link angle), (K,).
        forward_velocity: CM velocity along the heading [m/s], (K,).
    """

    __repr__ = compact_repr

    spec: GaitSpec
    t: np.ndarray
    cm_position: np.ndarray
    cm_velocity: np.ndarray
    heading: np.ndarray
    forward_velocity: np.ndarray

    def check_finite(self) -> None:
        for name in ("t", "cm_position", "cm_velocity", "heading", "forward_velocity"):
            a = np.asarray(getattr(self, name), dtype=float)
            bad = ~np.isfinite(a)
            if bad.any():
                k = int(np.argwhere(bad)[0][0])
                raise ValueError(f"calibration data for gait {self.spec.name!r}: {name} holds "
                                 f"{int(bad.sum())} NaN/inf value(s), the first at sample {k}"
                                 f" (t = {self.t[k] if np.isfinite(self.t[k]) else 'nan'} s)")


@dataclass(frozen=True, eq=False)
class CalibrationData:
    """Reference runs of a gait set.

    Attributes:
        runs: one :class:`GaitRun` per gait.
        source: the model that produced them (``"complex"``, or
            ``"control-oriented"`` for recovery tests).
        n_links: N.
        samples_per_period: samples per gait period of the grid.
        settings: how the runs were made (reference coefficients, tolerances).
    """

    __repr__ = compact_repr

    runs: tuple[GaitRun, ...]
    source: str
    n_links: int
    samples_per_period: int
    settings: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "runs", tuple(self.runs))
        names = [r.spec.name for r in self.runs]
        if len(set(names)) != len(names):
            raise ValueError(f"gait names must be unique, got {names}")

    def check_finite(self) -> None:
        for r in self.runs:
            r.check_finite()

    def select(self, role: str | None = None, names=None) -> list[GaitRun]:
        """The runs of ``role`` and among ``names`` (an unknown name is an error).

        Args:
            role: ``"train"``, ``"test"`` or None (every role).
            names: gait names to keep, or None (every gait).
        """
        runs = [r for r in self.runs if role is None or r.spec.role == role]
        if names is not None:
            names = list(names)
            unknown = set(names) - {r.spec.name for r in self.runs}
            if unknown:
                raise ValueError(f"unknown gait(s) {sorted(unknown)}; the data hold "
                                 f"{[r.spec.name for r in self.runs]}")
            runs = [r for r in runs if r.spec.name in names]
        return runs

    @property
    def train(self) -> list[GaitRun]:
        return self.select("train")

    @property
    def test(self) -> list[GaitRun]:
        return self.select("test")

    # ------------------------------------------------------------------ file I/O
    def to_xarray(self):
        import xarray as xr

        t = np.concatenate([r.t for r in self.runs])
        gid = np.concatenate([np.full(r.t.size, i) for i, r in enumerate(self.runs)])
        cat = lambda name: np.concatenate([np.asarray(getattr(r, name)) for r in self.runs])
        ds = xr.Dataset(
            {
                "time": (("sample",), t, {"units": "s"}),
                "gait_index": (("sample",), gid.astype(np.int32)),
                "cm_position": (("sample", "axis"), cat("cm_position"), {"units": "m"}),
                "cm_velocity": (("sample", "axis"), cat("cm_velocity"), {"units": "m/s"}),
                "heading": (("sample",), cat("heading"), {"units": "rad"}),
                "forward_velocity": (("sample",), cat("forward_velocity"), {"units": "m/s"}),
                "amplitude": (("gait",), [r.spec.amplitude for r in self.runs], {"units": "rad"}),
                "frequency": (("gait",), [r.spec.frequency for r in self.runs],
                              {"units": "rad/s"}),
                "phase_shift": (("gait",), [r.spec.phase_shift for r in self.runs],
                                {"units": "rad"}),
            },
            coords={"axis": ["x", "y"], "gait": [r.spec.name for r in self.runs]},
        )
        ds.attrs.update(
            title="snakeocp calibration data",
            source_model=self.source, n_links=int(self.n_links),
            samples_per_period=int(self.samples_per_period),
            gaits=json.dumps([r.spec.to_dict() for r in self.runs]),
            settings=json.dumps(self.settings))
        return ds

    def to_netcdf(self, path) -> Path:
        """Write the runs to one netCDF file (scipy engine); returns the path.

        Args:
            path: the file to write.
        """
        path = Path(path)
        self.to_xarray().to_netcdf(path, engine="scipy")
        return path

    @classmethod
    def from_netcdf(cls, path) -> "CalibrationData":
        """Read a file written by :meth:`to_netcdf`; NaN in the data is an error.

        Args:
            path: the file to read.
        """
        import xarray as xr

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"calibration data file {path} does not exist")
        try:
            with xr.open_dataset(path, engine="scipy") as ds:
                ds = ds.load()
        except (TypeError, ValueError, OSError) as err:      # not (or a damaged) netCDF 3
            words = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise ValueError(f"calibration data file {path} cannot be read as netCDF: "
                             f"{words}") from None
        for key in ("gaits", "source_model", "n_links", "samples_per_period"):
            if key not in ds.attrs:
                raise ValueError(f"{path}: not a snakeocp calibration data file "
                                 f"(attribute {key!r} missing)")
        for key in ("gait_index", "time", "cm_position", "cm_velocity", "heading",
                    "forward_velocity"):
            if key not in ds.variables:
                raise ValueError(f"{path}: not a snakeocp calibration data file "
                                 f"(variable {key!r} missing)")
        specs = [GaitSpec.from_dict(d) for d in json.loads(ds.attrs["gaits"])]
        gid = np.asarray(ds["gait_index"].values)
        runs = []
        for i, spec in enumerate(specs):
            m = gid == i
            runs.append(GaitRun(spec, np.asarray(ds["time"].values[m], dtype=float),
                                np.asarray(ds["cm_position"].values[m], dtype=float),
                                np.asarray(ds["cm_velocity"].values[m], dtype=float),
                                np.asarray(ds["heading"].values[m], dtype=float),
                                np.asarray(ds["forward_velocity"].values[m], dtype=float)))
        data = cls(tuple(runs), str(ds.attrs["source_model"]), int(ds.attrs["n_links"]),
                   int(ds.attrs["samples_per_period"]), json.loads(ds.attrs.get("settings", "{}")))
        try:
            data.check_finite()
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
        return data


def generate_data(specs, *, n_links: int = 10, samples_per_period: int = 16,
                  source: str = "complex", params=None, amplitude_map: float | dict | None = None,
                  rtol: float = 1e-8, atol: float = 1e-8,
                  progress: Callable[[int, int, str], None] | None = None) -> CalibrationData:
    """Simulate the reference model for every gait of ``specs``.

    Args:
        specs: a list of :class:`GaitSpec` (non-empty).
        n_links: N.
        samples_per_period: samples per gait period of the output grid (>= 4).
        source: ``"complex"`` (default) or ``"control-oriented"``; the latter makes
            synthetic data for recovery tests.
        params: coefficients of the source model (default: its paper preset).
        amplitude_map: only for a source model whose joints are not angles (the
            control-oriented model's are displacements): joint displacement amplitude
            per rad of ``spec.amplitude`` [m/rad], one number or a dict per pattern
            (default the paper's pairing, ``model.joint.per_radian``, equal to
            :data:`PAPER_AMPLITUDE_MAP`).
        rtol, atol: integrator tolerances.
        progress: called as ``progress(i, n, name)`` after each gait.

    Raises:
        SolveInterrupted: Ctrl-C after at least one finished run; its ``result`` is a
            :class:`CalibrationData` of the finished runs (a KeyboardInterrupt).
    """
    specs = list(specs)
    if not specs:
        raise ValueError("the gait set is empty: give at least one gait")
    if int(samples_per_period) != samples_per_period or not 4 <= samples_per_period <= 10_000:
        raise ValueError(f"samples_per_period must be an integer in [4, 10000], got "
                         f"{samples_per_period}")
    key = canonical_model_name(source)
    if key is None:
        raise ValueError(f"source must be 'complex' or 'control-oriented', got {source!r}")
    params = params or paper_params(key, n_links)
    model = make_model(key, params)
    # the specs give joint angles; a model whose joints are not angles runs them
    # through the amplitude map (default: the paper's equivalence its joint declares)
    if model.joint.is_angle and amplitude_map is not None:
        raise ValueError(f"amplitude_map applies only to source models whose joints are "
                         f"not angles (the {key} model's are)")
    k = model.joint.per_radian if amplitude_map is None else amplitude_map
    settings = {"params": dict(zip(model.param_names, model.params_vector(params).tolist())),
                "rtol": rtol, "atol": atol}
    if not model.joint.is_angle:
        settings["amplitude_map"] = k
    runs: list[GaitRun] = []
    try:
        for i, spec in enumerate(specs):
            gait = spec.gait(joint_amplitude(spec.amplitude, spec.pattern, k))
            tr = simulate(model, gait, spec.controller, solver="idas",
                          timepts=spec.timepts(samples_per_period), params=params,
                          rtol=rtol, atol=atol)
            runs.append(GaitRun(spec, tr.t, tr.cm_position, tr.cm_velocity, tr.heading,
                                tr.forward_velocity))
            if progress is not None:
                progress(i + 1, len(specs), spec.name)
    except KeyboardInterrupt as exc:
        if not runs:
            raise
        partial = CalibrationData(tuple(runs), key, n_links, int(samples_per_period), settings)
        raise SolveInterrupted(f"interrupted by the user after {len(runs)} of {len(specs)} "
                              f"reference runs", partial) from exc
    return CalibrationData(tuple(runs), key, n_links, int(samples_per_period), settings)
