"""What a sweep computes: the swept parameters, their values and the run settings.

A :class:`SweepSpec` names the model, the gait pattern, the fixed values of
every parameter (``base``), a **grid** (the Cartesian product of value lists)
and/or a set of **random samples** (uniform on ``[low, high]``, drawn once from
``seed``). With both, every grid point is run with the same random samples
(common random numbers), so grid points stay comparable: the points are
``product(grid axes..., samples)`` with the sample index innermost.

The sweepable names, their units and ranges are in :mod:`.parameters`.

Everything is validated when the spec is built, so a bad name, an empty grid
or a value out of range fails before any simulation starts.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..gaits import PATTERNS
from ..params import check_finite, check_integer
from ..scenarios import PAPER_AMPLITUDE
from .parameters import (GAIT_PARAMETERS, MODELS, base_values, canonical_name, check_value,
                         inert_names, joint_layout, model_key, switch_options,
                         sweepable_names, unit_of)

__all__ = ["SweepSpec", "GAIT_PARAMETERS", "MODELS", "SCHEDULED", "sweepable_names"]

#: the most samples one point simulates (all held in memory at once: at N = 100 a
#: million samples are about 8 GB)
MAX_SAMPLES = 1_000_000


#: the control-oriented coefficients a gait schedule sets
SCHEDULED = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3")


def _value_check(model: str, scheduled: bool):
    """:func:`.parameters.check_value`, with a schedule's alpha and offset checked
    as the complex model's joint angles."""
    if not scheduled:
        return check_value

    def check(model_, name, value, base, options):
        if name in ("alpha", "offset"):
            return check_value("complex", name, value, base, options)
        return check_value(model_, name, value, base, options)
    return check


def _check_scheduled_names(names, n_links: int, grid: dict, random: dict, base: dict):
    """Refuse what a schedule sets (its coefficients, another N)."""
    clash = sorted(set(names) & set(SCHEDULED))
    if clash:
        raise ValueError(f"{', '.join(clash)}: the gait schedule sets these coefficients "
                         f"at every point; they cannot be swept or fixed with it")
    values = list(grid.get("n_links", ())) + list(random.get("n_links", ())) + (
        [base["n_links"]] if "n_links" in base else [])
    if any(int(v) != n_links for v in values):
        raise ValueError(f"n_links: the gait schedule is calibrated for N = {n_links} "
                         f"links; other N cannot be swept with it")


def _checked_grid(axes: dict, model: str, base: dict, options: dict,
                  check=check_value) -> dict:
    """The grid axes with canonical names and validated values (tuples)."""
    grid = {}
    for k, values in axes.items():
        name = canonical_name(k, model)
        if name in grid:
            raise ValueError(f"grid axis {name!r} given twice")
        if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
            values = [values]
        vals = list(values)
        if len(vals) == 0:
            raise ValueError(f"grid axis {name!r} is empty: give at least one value")
        vals = [check(model, name, v, base, options) for v in vals]
        if len(set(vals)) != len(vals):
            raise ValueError(f"grid axis {name!r} repeats a value: {vals}")
        grid[name] = tuple(vals)
    return grid


def _checked_random(ranges: dict, grid: dict, model: str, base: dict,
                    options: dict, check=check_value) -> dict:
    """The random ranges with canonical names and validated ``(low, high)``."""
    random = {}
    for k, rng in ranges.items():
        name = canonical_name(k, model)
        if name in grid or name in random:
            raise ValueError(f"parameter {name!r} is both a grid axis and random, "
                             "or random twice")
        try:
            low, high = rng
        except (TypeError, ValueError):
            raise ValueError(f"random range of {name!r} must be (low, high), "
                             f"got {rng!r}") from None
        low = check(model, name, low, base, options)
        high = check(model, name, high, base, options)
        if not high > low:
            raise ValueError(f"random range of {name!r} must have high > low, "
                             f"got [{low}, {high}]")
        random[name] = (low, high)
    return random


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
        solver: ``"idas"`` or ``"cvodes"``: the full loop's integrator where
            compilation is off or the controller is ``"torque"``; compiled under
            the acceleration PD every point runs the reduced closed loop on DOP853
            at ``rtol``, ``atol`` instead (:mod:`snakeocp.sweeps.reduced`).
        schedule: a gait schedule's tables (``Schedule.to_dict()``, the file of
            ``snakeocp calibrate --schedule``) for the control-oriented model, or
            None. With it ``alpha`` and ``offset`` are the complex model's joint
            angles [rad] that each point stands for, the schedule gives the point's
            coefficients and amplitude map (offsets map with the same multiplier),
            and the powers are in complex-model watts (times the scheduled power
            factor); the coefficients it sets (:data:`SCHEDULED`) cannot be swept
            or fixed, and N is the schedule's.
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
    schedule: dict | None = None

    def __post_init__(self):
        for name in ("grid", "random", "base", "options"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise TypeError(f"{name} must be a dict {{name: value(s)}}, got "
                                f"{type(value).__name__} {value!r}")
        model = model_key(self.model)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "options", self._checked_settings(model))
        options = self.options
        base = base_values(model)
        check = _value_check(model, self._checked_schedule(model, base))
        given_base = {canonical_name(k, model): v for k, v in self.base.items()}
        base.update(given_base)
        for k in list(given_base):
            base[k] = check(model, k, base[k], base, options)
        object.__setattr__(self, "base", {k: base[k] for k in given_base})

        if not self.grid and not self.random:
            raise ValueError("a sweep needs at least one grid axis or random parameter")
        grid = _checked_grid(self.grid, model, base, options, check)
        random = _checked_random(self.random, grid, model, base, options, check)
        if self.schedule is not None:
            _check_scheduled_names(set(given_base) | set(grid) | set(random),
                                   int(self.schedule["n_links"]), grid, random,
                                   given_base)
        for name in grid:
            if name in given_base:
                raise ValueError(f"{name!r} is both fixed in base and a grid axis")
        for name in random:
            if name in given_base:
                raise ValueError(f"{name!r} is both fixed in base and random")
        check_integer("seed", self.seed)
        check_integer("samples", self.samples)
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

    def _checked_schedule(self, model: str, base: dict) -> bool:
        """Check the schedule (a round trip through the strict loader); with one the
        default alpha is the complex model's 13.9 deg. Returns whether there is one."""
        if self.schedule is None:
            return False
        from ..calibration.schedule import Schedule

        if joint_layout(model).is_angle:
            raise ValueError(f"a gait schedule sets the control-oriented model's "
                             f"coefficients; it does not apply to the {model} model")
        sched = Schedule.from_dict(json.loads(json.dumps(self.schedule)), "the schedule")
        if self.pattern not in sched.envelope:
            raise ValueError(f"the schedule has no envelope for the {self.pattern} pattern")
        tables = sched.to_dict()
        tables["metadata"] = {}       # design and validation: not needed by the points
        object.__setattr__(self, "schedule", tables)
        base["alpha"] = PAPER_AMPLITUDE["complex"]
        base["n_links"] = sched.n_links
        return True

    def _checked_settings(self, model: str) -> dict:
        """Validate the run settings; return the model options as booleans."""
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        if self.controller not in ("acceleration", "torque"):
            raise ValueError(f"controller must be 'acceleration' or 'torque', "
                             f"got {self.controller!r}")
        if self.solver not in ("idas", "cvodes"):
            raise ValueError(f"solver must be 'idas' or 'cvodes', got {self.solver!r}")
        allowed_opts = switch_options(model)
        for k in self.options:
            if k not in allowed_opts:
                raise ValueError(f"unknown model option {k!r} for the {model} model; "
                                 f"allowed: {allowed_opts or 'none'}")
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v < 1):
                raise ValueError(f"{name} must be in (0, 1), got {v!r}")
        for name in ("periods", "average_periods", "steady_tol"):
            check_finite(name, getattr(self, name))
        check_integer("samples_per_period", self.samples_per_period)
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
        if self.periods * self.samples_per_period > MAX_SAMPLES:   # each point's are in memory
            raise ValueError(f"periods * samples_per_period is {self.periods:g} * "
                             f"{self.samples_per_period} = "
                             f"{self.periods * self.samples_per_period:.3g} samples per point, "
                             f"more than {MAX_SAMPLES:,}: fewer periods or samples per period")
        return {k: bool(v) for k, v in self.options.items()}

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
        """The swept values of point ``index`` (row-major over :attr:`shape`).

        Args:
            index: the point, in ``[0, n_points)``.
        """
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
        """Everything a worker needs to evaluate point ``index`` (plain data).

        Args:
            index: the point, in ``[0, n_points)``.
        """
        values = dict(self._resolved_base)
        values.update(self.point(index))
        return {"index": index, "model": self.model, "pattern": self.pattern,
                "values": values, "controller": self.controller,
                "options": dict(self.options), "periods": float(self.periods),
                "average_periods": int(self.average_periods),
                "samples_per_period": int(self.samples_per_period),
                "steady_tol": float(self.steady_tol), "rtol": float(self.rtol),
                "atol": float(self.atol), "solver": self.solver,
                **({} if self.schedule is None else {"schedule": self.schedule})}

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
                "solver": self.solver,
                # only with a schedule: older sweep files keep their fingerprints
                **({} if self.schedule is None else {"schedule": self.schedule})}

    @classmethod
    def from_dict(cls, d: dict) -> "SweepSpec":
        """The spec of :meth:`to_dict` (as stored in a result file's header).

        Args:
            d: the dict of :meth:`to_dict`.
        """
        d = dict(d)
        d["random"] = {k: tuple(v) for k, v in d.get("random", {}).items()}
        return cls(**d)

    def fingerprint(self) -> str:
        """A hash of everything that determines the results."""
        # the resolved base holds the preset values too: a changed preset is a new sweep
        return self._hash(self._resolved_base)

    def fingerprints(self) -> tuple[str, ...]:
        """:meth:`fingerprint` and the hash without the coefficients that have no
        effect under the options (:func:`.parameters.inert_names`): a result file
        whose header holds either is this sweep. (A model that gains a coefficient
        that is inert by default, as the control-oriented current, changes the
        first but not the second, so its older files still resume.)"""
        inert = set(inert_names(self.model, self.options)) - set(self.swept) - set(self.base)
        lean = {k: v for k, v in self._resolved_base.items() if k not in inert}
        return (self.fingerprint(), self._hash(lean))

    def _hash(self, resolved_base: dict) -> str:
        text = json.dumps({**self.to_dict(), "resolved_base": resolved_base},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def unit(self, name: str) -> str:
        """The unit of a sweepable parameter of this spec's model.

        Args:
            name: a sweepable name.
        """
        if self.schedule is not None and name in ("alpha", "offset"):
            return "rad"          # the complex model's joint angle
        return unit_of(self.model, name)

    def values_of(self, name: str) -> list:
        """Values of a swept parameter along its axis (grid) or per sample (random).

        Args:
            name: a swept parameter.
        """
        if name in self.grid:
            return list(self.grid[name])
        if name in self.random:
            return list(self._draws[name])
        raise ValueError(f"{name!r} is not swept; swept: {self.swept}")
