"""What a sweep computes: the swept parameters, their values and the run settings.

A :class:`SweepSpec` names the model, the gait pattern, the fixed values of
every parameter (``base``), a **grid** (the Cartesian product of value lists)
and/or a set of **random samples** (uniform on ``[low, high]``, drawn once from
``seed``). With both, every grid point is run with the same random samples
(common random numbers), so grid points stay comparable: the points are
``product(grid axes..., samples)`` with the sample index innermost.

Sweepable names (SI units; joint quantities in the model's joint unit, rad for
the complex model and m for the control-oriented one):

* gait and controller: ``alpha`` (amplitude), ``omega`` [rad/s], ``beta``
  [rad], ``offset`` (constant joint offset phi_0), ``n_links`` (alias ``N``),
  ``kp``, ``kd``;
* model coefficients: the fields of :class:`~snakeocp.params.ComplexParams`
  (``mass``, ``half_length``, ``inertia``, ``c_t``, ``c_n``, ``mu_n``,
  ``lambda_1``, ``lambda_2``, ``lambda_3``, ``c_t2``, ``c_n2``, ``current_x``,
  ``current_y``) or of :class:`~snakeocp.params.ControlOrientedParams`
  (``mass``, ``link_length``, ``c_t``, ``c_n``, ``mu_n``, ``lambda_1``,
  ``lambda_2``, ``lambda_3``). A swept coefficient replaces that one field;
  the others keep their base values (sweeping ``mass`` does not change
  ``inertia``).

Everything is validated when the spec is built, so a bad name, an empty grid
or a value out of range fails before any simulation starts.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..gaits import PATTERNS
from ..params import (MODEL_NAMES, ComplexParams, ControlOrientedParams, canonical_model_name,
                      paper_params, params_class)
from ..scenarios import PAPER_AMPLITUDE

__all__ = ["SweepSpec", "GAIT_PARAMETERS", "MODELS", "sweepable_names"]

MODELS = MODEL_NAMES
#: gait and controller parameters every model accepts
GAIT_PARAMETERS = ("alpha", "omega", "beta", "offset", "n_links", "kp", "kd")
_ALIASES = {"N": "n_links"}
_COEFFICIENTS = {
    "complex": tuple(ComplexParams.SYMBOLS),
    "control-oriented": tuple(ControlOrientedParams.SYMBOLS),
}
_UNITS = {
    "complex": {"alpha": "rad", "offset": "rad", "mass": "kg", "half_length": "m",
                "inertia": "kg m^2", "c_t": "N s/m", "c_n": "N s/m", "mu_n": "kg",
                "lambda_1": "kg m^2", "lambda_2": "N m s", "lambda_3": "N m s^2",
                "c_t2": "N s^2/m^2", "c_n2": "N s^2/m^2", "current_x": "m/s",
                "current_y": "m/s"},
    "control-oriented": {"alpha": "m", "offset": "m", "mass": "kg", "link_length": "m",
                         "c_t": "N s/m", "c_n": "N s/m", "mu_n": "kg",
                         "lambda_1": "1/s", "lambda_2": "1/m^2", "lambda_3": "-"},
}
_COMMON_UNITS = {"omega": "rad/s", "beta": "rad", "n_links": "-", "kp": "1/s^2",
                 "kd": "1/s"}


def sweepable_names(model: str) -> tuple[str, ...]:
    """All names a sweep of ``model`` may vary or fix."""
    return GAIT_PARAMETERS + _COEFFICIENTS[_model_key(model)]


def unit_of(model: str, name: str) -> str:
    return _UNITS[_model_key(model)].get(name, _COMMON_UNITS.get(name, ""))


def _model_key(model: str) -> str:
    key = canonical_model_name(model)
    if key is None:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    return key


def _canonical(name: str, model: str) -> str:
    name = _ALIASES.get(name, name)
    allowed = sweepable_names(model)
    if name not in allowed:
        raise ValueError(f"unknown sweep parameter {name!r} for the {model} model; "
                         f"allowed: {', '.join(allowed)} (N is an alias of n_links)")
    return name


def _base_values(model: str) -> dict:
    """Defaults: the paper's gait (Figs. 5/6, no offset) and the model's preset."""
    params = paper_params(model)
    base = {"alpha": PAPER_AMPLITUDE[model], "omega": math.radians(120.0),
            "beta": math.radians(40.0), "offset": 0.0, "n_links": 10, "kp": 200.0,
            "kd": 50.0}
    base.update(zip(params.SYMBOLS, (float(v) for v in params.vector())))
    return base


def check_value(model: str, name: str, value, base: dict, options: dict) -> float | int:
    """Validate one value of a sweepable parameter; return it as float (int for N)."""
    if name == "n_links":
        if isinstance(value, bool) or not float(value).is_integer():
            raise ValueError(f"n_links (N) must be an integer in [2, 100], got {value!r}")
        value = int(value)
        if not 2 <= value <= 100:
            raise ValueError(f"n_links (N) must be in [2, 100], got {value}")
        return value
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    unit = unit_of(model, name)
    if name == "omega":
        if value <= 0:
            raise ValueError(f"omega must be > 0 rad/s, got {value}")
    elif name in ("alpha", "offset"):
        # a joint angle (complex) or a joint length, at most a link (control-oriented)
        upper = math.pi / 2 if model == "complex" else base["link_length"]
        if name == "alpha" and not 0 <= value <= upper:
            raise ValueError(f"alpha must be in [0, {upper:g}] {unit} for the {model} "
                             f"model, got {value}")
        if name == "offset" and abs(value) > upper:
            raise ValueError(f"offset must be in [-{upper:g}, {upper:g}] {unit} for the "
                             f"{model} model, got {value}")
    elif name in ("kp", "kd"):
        if value < 0:
            raise ValueError(f"{name} must be >= 0 {unit}, got {value}")
    elif name in ("c_t2", "c_n2") and not options.get("quadratic_drag"):
        raise ValueError(f"{name} has no effect unless the complex model is built with "
                         "quadratic_drag=True")
    elif name in ("current_x", "current_y") and not options.get("current"):
        raise ValueError(f"{name} has no effect unless the complex model is built with "
                         "current=True")
    if name in _COEFFICIENTS[model] and not name.startswith("current"):
        cls = params_class(model)
        fixed = {k: base[k] for k in cls.SYMBOLS if not k.startswith("current")}
        fixed[name] = value
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cls(**fixed)          # the dataclass states each coefficient's range
    return value


@dataclass(frozen=True)
class SweepSpec:
    """A sweep over gait parameters and model coefficients.

    Attributes:
        model: ``"complex"`` or ``"control-oriented"``.
        pattern: ``"lateral"`` (eq. 5) or ``"eel"`` (eq. 6).
        grid: ``{name: values}``; the points are the Cartesian product in the
            order the axes are given.
        random: ``{name: (low, high)}``, uniform samples (integers, inclusive, for
            ``n_links``); needs ``samples``.
        samples: number of random samples (0 without ``random``).
        seed: seed of the random samples.
        base: fixed values of any sweepable parameter (defaults: the paper's gait
            of Figs. 5/6 without offset and the model's preset coefficients).
        periods: gait periods simulated per point, from the zero state.
        average_periods: the last periods over which the metrics are averaged.
        samples_per_period: output samples per gait period (the averages use the
            trapezoidal rule on these samples).
        steady_tol: relative change of the per-period mean forward velocity and
            mean absolute power between the last two periods below which a point
            counts as steady.
        controller: ``"acceleration"`` (PD law (41), default) or ``"torque"``.
        options: structural model options (complex: ``quadratic_drag``,
            ``current``).
        rtol, atol: integrator tolerances.
        solver: ``"idas"`` or ``"cvodes"``.
    """

    model: str = "complex"
    pattern: str = "lateral"
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    base: dict = field(default_factory=dict)
    periods: float = 20
    average_periods: float = 4
    samples_per_period: int = 40
    steady_tol: float = 0.01
    controller: str = "acceleration"
    options: dict = field(default_factory=dict)
    rtol: float = 1e-6
    atol: float = 1e-6
    solver: str = "idas"

    def __post_init__(self):
        model = _model_key(self.model)
        object.__setattr__(self, "model", model)
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        if self.controller not in ("acceleration", "torque"):
            raise ValueError(f"controller must be 'acceleration' or 'torque', "
                             f"got {self.controller!r}")
        if self.solver not in ("idas", "cvodes"):
            raise ValueError(f"solver must be 'idas' or 'cvodes', got {self.solver!r}")
        allowed_opts = ("quadratic_drag", "current") if model == "complex" else ()
        for k in self.options:
            if k not in allowed_opts:
                raise ValueError(f"unknown model option {k!r} for the {model} model; "
                                 f"allowed: {allowed_opts or 'none'}")
        options = {k: bool(v) for k, v in self.options.items()}
        object.__setattr__(self, "options", options)

        # numerical settings
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v < 1):
                raise ValueError(f"{name} must be in (0, 1), got {v!r}")
        if not (math.isfinite(self.periods) and self.periods > 0):
            raise ValueError(f"periods must be > 0, got {self.periods!r}")
        if not (math.isfinite(self.average_periods) and 1 <= self.average_periods):
            raise ValueError(f"average_periods must be >= 1, got {self.average_periods!r}")
        if self.average_periods > self.periods:
            raise ValueError(f"average_periods ({self.average_periods}) must not exceed "
                             f"periods ({self.periods})")
        if float(self.average_periods) != int(self.average_periods):
            raise ValueError(f"average_periods must be a whole number, got "
                             f"{self.average_periods!r}")
        if (isinstance(self.samples_per_period, bool)
                or int(self.samples_per_period) != self.samples_per_period
                or not 8 <= self.samples_per_period <= 10000):
            raise ValueError(f"samples_per_period must be an integer in [8, 10000], "
                             f"got {self.samples_per_period!r}")
        if not (math.isfinite(self.steady_tol) and self.steady_tol > 0):
            raise ValueError(f"steady_tol must be > 0, got {self.steady_tol!r}")
        if float(self.periods * self.samples_per_period) != int(
                round(self.periods * self.samples_per_period)):
            raise ValueError("periods * samples_per_period must be a whole number of samples")

        # values
        base = _base_values(model)
        given_base = {}
        for k, v in self.base.items():
            given_base[_canonical(k, model)] = v
        base.update(given_base)
        for k in list(given_base):
            base[k] = check_value(model, k, base[k], base, options)
        object.__setattr__(self, "base", {k: base[k] for k in given_base})

        if not self.grid and not self.random:
            raise ValueError("a sweep needs at least one grid axis or random parameter")
        grid = {}
        for k, values in self.grid.items():
            name = _canonical(k, model)
            if name in grid:
                raise ValueError(f"grid axis {name!r} given twice")
            if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
                values = [values]
            vals = list(values)
            if len(vals) == 0:
                raise ValueError(f"grid axis {name!r} is empty: give at least one value")
            vals = [check_value(model, name, v, base, options) for v in vals]
            if len(set(vals)) != len(vals):
                raise ValueError(f"grid axis {name!r} repeats a value: {vals}")
            grid[name] = tuple(vals)
        random = {}
        for k, rng in self.random.items():
            name = _canonical(k, model)
            if name in grid or name in random:
                raise ValueError(f"parameter {name!r} is both a grid axis and random, "
                                 "or random twice")
            try:
                low, high = rng
            except (TypeError, ValueError):
                raise ValueError(f"random range of {name!r} must be (low, high), "
                                 f"got {rng!r}") from None
            low = check_value(model, name, low, base, options)
            high = check_value(model, name, high, base, options)
            if not high > low:
                raise ValueError(f"random range of {name!r} must have high > low, "
                                 f"got [{low}, {high}]")
            random[name] = (low, high)
        for name in grid:
            if name in given_base:
                raise ValueError(f"{name!r} is both fixed in base and a grid axis")
        for name in random:
            if name in given_base:
                raise ValueError(f"{name!r} is both fixed in base and random")
        if random:
            if isinstance(self.samples, bool) or int(self.samples) != self.samples \
                    or self.samples < 1:
                raise ValueError(f"samples must be an integer >= 1 with random "
                                 f"parameters, got {self.samples!r}")
        elif self.samples:
            raise ValueError("samples given without any random parameter")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "random", random)
        object.__setattr__(self, "samples", int(self.samples))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "_resolved_base", base)
        object.__setattr__(self, "_draws", self._draw())

    # ---------------------------------------------------------------- points
    def _draw(self) -> dict:
        rng = np.random.default_rng(self.seed)
        draws = {}
        for name, (low, high) in self.random.items():
            if name == "n_links":
                draws[name] = [int(v) for v in rng.integers(low, high, self.samples,
                                                            endpoint=True)]
            else:
                draws[name] = [float(v) for v in rng.uniform(low, high, self.samples)]
        return draws

    @property
    def swept(self) -> tuple[str, ...]:
        """Names of the swept parameters: grid axes, then random ones."""
        return tuple(self.grid) + tuple(self.random)

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the labelled result: grid axis lengths, then ``samples``."""
        return tuple(len(v) for v in self.grid.values()) + (
            (self.samples,) if self.random else ())

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def point(self, index: int) -> dict:
        """The swept values of point ``index`` (row-major over :attr:`shape`)."""
        if not 0 <= index < self.n_points:
            raise IndexError(f"point index {index} outside [0, {self.n_points})")
        idx = np.unravel_index(index, self.shape)
        out = {name: vals[i] for (name, vals), i in zip(self.grid.items(), idx)}
        if self.random:
            s = int(idx[-1])
            out.update({name: self._draws[name][s] for name in self.random})
        return out

    def points(self):
        """``(index, swept values)`` of every point, in order."""
        for i in range(self.n_points):
            yield i, self.point(i)

    def settings(self, index: int) -> dict:
        """Everything a worker needs to evaluate point ``index`` (plain data)."""
        values = dict(self._resolved_base)
        values.update(self.point(index))
        return {"index": index, "model": self.model, "pattern": self.pattern,
                "values": values, "controller": self.controller,
                "options": dict(self.options), "periods": float(self.periods),
                "average_periods": int(self.average_periods),
                "samples_per_period": int(self.samples_per_period),
                "steady_tol": float(self.steady_tol), "rtol": float(self.rtol),
                "atol": float(self.atol), "solver": self.solver}

    # ---------------------------------------------------------------- identity
    def to_dict(self) -> dict:
        return {"model": self.model, "pattern": self.pattern,
                "grid": {k: list(v) for k, v in self.grid.items()},
                "random": {k: list(v) for k, v in self.random.items()},
                "samples": self.samples, "seed": self.seed, "base": dict(self.base),
                "periods": self.periods, "average_periods": self.average_periods,
                "samples_per_period": self.samples_per_period,
                "steady_tol": self.steady_tol, "controller": self.controller,
                "options": dict(self.options), "rtol": self.rtol, "atol": self.atol,
                "solver": self.solver}

    @classmethod
    def from_dict(cls, d: dict) -> "SweepSpec":
        d = dict(d)
        d["random"] = {k: tuple(v) for k, v in d.get("random", {}).items()}
        return cls(**d)

    def fingerprint(self) -> str:
        """A hash of everything that determines the results."""
        # the resolved base holds the preset values too: a changed preset is a new sweep
        text = json.dumps({**self.to_dict(), "resolved_base": self._resolved_base},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def unit(self, name: str) -> str:
        return unit_of(self.model, name)

    def values_of(self, name: str) -> list:
        """Values of a swept parameter along its axis (grid) or per sample (random)."""
        if name in self.grid:
            return list(self.grid[name])
        if name in self.random:
            return list(self._draws[name])
        raise ValueError(f"{name!r} is not swept; swept: {self.swept}")
