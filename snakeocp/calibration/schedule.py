"""A gait-scheduled calibration: control-oriented coefficients that depend on the gait.

Eq. (40)'s propulsion is quadratic in the joint motion while the complex model's
mean speed grows as alpha^1.0-1.6 (docs/calibration.md, finding 2), so no one
set of constants predicts the complex model across gaits. A :class:`Schedule`
keeps the structure of eq. (40) and lets the quantities a fit can identify
depend smoothly on the gait ``(pattern, alpha, omega, beta)``:

* ``amplitude_map``: k [m/rad], control-oriented joint displacement per radian
  of the complex model's joint angle; the offset ``phi_0`` maps with the same
  multiplier (linear in phi_0);
* ``lambda_1_ratio = lambda_1 / (1 + lambda_3)`` [1/s] and ``turning_gain =
  lambda_2 / lambda_1`` (dimensionless): eq. (40f) depends on ``lambda_1/(1 +
  lambda_3)`` and ``lambda_2/(1 + lambda_3)`` only, and their ratio, the
  steady turning rate per unit of ``v_t ebar^T phi/(N-1)``, is what the heading
  pins best (the per-gait values of lambda_1 and lambda_2 alone scatter by
  +-40 %, their ratio follows a quadratic in the gait to 10 %);
* ``power_factor``: complex-model actuator power per control-oriented actuator
  power (dimensionless), so that a power budget means the same watts in both;
* ``c_t`` and ``c_n_excess = c_n - c_t`` (so ``c_n > c_t`` by construction)
  and ``mu_n``;
* optionally ``turn_drag``, kappa: in a turn c_t becomes ``c_t (1 + kappa
  (phi_0/alpha)^2)`` (:mod:`.scheduled_run`), so that eq. (40) can slow down in
  a turn as the complex model does; absent, kappa = 0.

Every quantity ``q`` is ``exp(P_q(u))`` (positive by construction), ``P_q`` a
polynomial of total degree 0 to 3 in the normalised gait parameters ``u =
2 (x - lo) / (hi - lo) - 1`` in ``[-1, 1]`` over the envelope, one per pattern
(degree 0: a constant). The file format is :meth:`Schedule.save` /
:meth:`Schedule.load`; the fit is :mod:`.schedule_fit`.
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..gaits import PATTERNS, Gait, OffsetSchedule
from ..params import ControlOrientedParams
from ..validity import EnvelopeWarning, check_schedule
from .scheduled_run import turn_drag_params
from .schedule_file import (checked_values, is_schedule_file, read_table, schedule_from_dict,
                            schedule_to_dict, write_table)

__all__ = ["ENVELOPE", "ENVELOPE_FIXED", "QUANTITIES", "OPTIONAL_QUANTITIES", "BOUNDS",
           "EnvelopeWarning", "GaitPoint", "LogPolynomial", "Schedule", "ScheduledCoefficients",
           "normalise", "monomials", "is_schedule_file"]

#: the gait envelope of the calibration, per pattern: (low, high) in degrees
#: (alpha: the complex model's joint amplitude; omega in deg/s; beta in deg)
ENVELOPE = {
    "lateral": {"alpha": (8.0, 30.0), "omega": (60.0, 180.0), "beta": (20.0, 60.0)},
    "eel": {"alpha": (8.0, 40.0), "omega": (60.0, 180.0), "beta": (20.0, 60.0)},
}
#: what else the calibration holds fixed (N, the PD gains, the complex model variant)
ENVELOPE_FIXED = {"n_links": 10, "kp": 200.0, "kd": 50.0, "complex_model": "paper"}
GAIT_PARAMETERS = ("alpha", "omega", "beta")

#: the scheduled quantities, in file order
QUANTITIES = ("amplitude_map", "c_t", "c_n_excess", "mu_n", "lambda_1_ratio",
              "turning_gain", "power_factor")
#: quantities a schedule may hold (absent: no effect)
OPTIONAL_QUANTITIES = ("turn_drag",)

#: bounds of every scheduled quantity, fixed before any fit: within a factor 30
#: of the paper's value (the amplitude map: of 0.043 m / 13.9 deg; the power
#: factor: of 1); the fit refuses a schedule that leaves them inside the envelope
_PAPER = ControlOrientedParams.paper(10)
_PAPER_VALUES = {
    "amplitude_map": 0.043 / math.radians(13.9),
    "c_t": _PAPER.c_t, "c_n_excess": _PAPER.c_n - _PAPER.c_t, "mu_n": _PAPER.mu_n,
    "lambda_1_ratio": _PAPER.lambda_1 / (1 + _PAPER.lambda_3),
    "lambda_2_ratio": _PAPER.lambda_2 / (1 + _PAPER.lambda_3),
    "power_factor": 1.0,
}
#: bounds of the per-gait values, and of every scheduled quantity (the turning
#: gain's follow from lambda_1's and lambda_2's)
BOUNDS = {q: (v / 30.0, v * 30.0) for q, v in _PAPER_VALUES.items()}
BOUNDS["turn_drag"] = (0.01, 300.0)
BOUNDS["turning_gain"] = (BOUNDS["lambda_2_ratio"][0] / BOUNDS["lambda_1_ratio"][1],
                          BOUNDS["lambda_2_ratio"][1] / BOUNDS["lambda_1_ratio"][0])


@dataclass(frozen=True)
class GaitPoint:
    """A gait of the envelope, in the complex model's units.

    Attributes:
        pattern: ``"lateral"`` or ``"eel"``.
        amplitude: alpha, the complex model's joint amplitude [rad].
        frequency: omega [rad/s].
        phase_shift: beta [rad].
    """

    pattern: str
    amplitude: float
    frequency: float
    phase_shift: float

    def __post_init__(self):
        if self.pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {self.pattern!r}")
        for name in ("amplitude", "frequency"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")

    @classmethod
    def from_degrees(cls, pattern: str, alpha_deg: float, omega_deg: float,
                     beta_deg: float) -> "GaitPoint":
        """The gait with alpha [deg], omega [deg/s], beta [deg].

        Args:
            pattern: ``"lateral"`` or ``"eel"``.
            alpha_deg: the complex model's joint amplitude [deg].
            omega_deg: omega [deg/s].
            beta_deg: beta [deg].
        """
        return cls(pattern, math.radians(alpha_deg), math.radians(omega_deg),
                   math.radians(beta_deg))

    @property
    def degrees(self) -> dict:
        """``{"alpha": deg, "omega": deg/s, "beta": deg}``."""
        return {"alpha": math.degrees(self.amplitude), "omega": math.degrees(self.frequency),
                "beta": math.degrees(self.phase_shift)}


def normalise(point: GaitPoint, envelope: dict | None = None) -> np.ndarray:
    """``u`` in ``[-1, 1]^3`` inside the envelope: ``2 (x - lo) / (hi - lo) - 1``.

    Args:
        point: the gait.
        envelope: ``{pattern: {param: (lo, hi)}}`` in degrees (default :data:`ENVELOPE`).
    """
    env = (envelope or ENVELOPE)[point.pattern]
    deg = point.degrees
    return np.array([2 * (deg[p] - env[p][0]) / (env[p][1] - env[p][0]) - 1
                     for p in GAIT_PARAMETERS])


def monomials(degree: int, n_vars: int = 3) -> tuple[tuple[int, ...], ...]:
    """Exponent tuples of every monomial of total degree <= ``degree``, in a fixed order.

    Args:
        degree: the total degree (>= 0).
        n_vars: the number of variables.
    """
    out = []
    for d in range(degree + 1):
        for combo in itertools.combinations_with_replacement(range(n_vars), d):
            e = [0] * n_vars
            for i in combo:
                e[i] += 1
            out.append(tuple(e))
    return tuple(out)


@dataclass(frozen=True)
class LogPolynomial:
    """``q(u) = exp(sum_j c_j prod_i u_i^e_ji)``: positive everywhere.

    Attributes:
        terms: the exponent tuples ``e_j`` (one per coefficient).
        coefficients: ``c_j``.
    """

    terms: tuple[tuple[int, ...], ...]
    coefficients: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "terms", tuple(tuple(int(x) for x in t) for t in self.terms))
        object.__setattr__(self, "coefficients", tuple(float(c) for c in self.coefficients))
        if len(self.terms) != len(self.coefficients):
            raise ValueError(f"a log-polynomial needs one coefficient per term, got "
                             f"{len(self.terms)} terms and {len(self.coefficients)} coefficients")
        if not all(math.isfinite(c) for c in self.coefficients):
            raise ValueError(f"log-polynomial coefficients must be finite, got {self.coefficients}")

    @classmethod
    def constant(cls, value: float) -> "LogPolynomial":
        """The constant ``value`` (> 0).

        Args:
            value: the value.
        """
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"a scheduled quantity must be > 0, got {value!r}")
        return cls(((0, 0, 0),), (math.log(value),))

    @property
    def degree(self) -> int:
        return max(sum(t) for t in self.terms)

    @staticmethod
    def basis(terms, u) -> np.ndarray:
        """The design matrix: rows of ``prod_i u_i^e_ji`` for each row of ``u``.

        Args:
            terms: the exponent tuples.
            u: normalised gait parameters, (3,) or (n, 3).
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        return np.stack([np.prod(u ** np.asarray(t), axis=1) for t in terms], axis=1)

    def log_value(self, u) -> np.ndarray | float:
        """``log q(u)``: a number for one point ``u`` (3,), an array for (n, 3).

        Args:
            u: normalised gait parameters.
        """
        u = np.asarray(u, dtype=float)
        out = self.basis(self.terms, u) @ np.asarray(self.coefficients)
        return float(out[0]) if u.ndim == 1 else out

    def __call__(self, u):
        return np.exp(self.log_value(u))


@dataclass(frozen=True)
class ScheduledCoefficients:
    """What a schedule gives for one gait.

    Attributes:
        gait: the gait (complex-model units).
        params: the control-oriented model's parameters (c_t, c_n, mu_n,
            lambda_1, lambda_2 with the schedule's lambda_3).
        amplitude_map: control-oriented joint displacement per radian of the
            complex model's joint angle [m/rad] (the offset uses the same).
        power_factor: complex-model actuator power per control-oriented actuator
            power at this gait (multiply the control-oriented power by it).
        inside: the gait lies inside the envelope.
        turn_drag: kappa of ``c_t (1 + kappa (phi_0/alpha)^2)`` (0: none); ``params``
            are those of straight swimming (:meth:`params_at`).
    """

    gait: GaitPoint
    params: ControlOrientedParams
    amplitude_map: float
    power_factor: float
    inside: bool
    turn_drag: float = 0.0

    def params_at(self, ratio: float) -> ControlOrientedParams:
        """The coefficients under the offset ``phi_0 = ratio * alpha``.

        Args:
            ratio: phi_0 / alpha (the same in both models).
        """
        return turn_drag_params(self.params, self.turn_drag, ratio)

    @property
    def joint_amplitude(self) -> float:
        """The control-oriented joint amplitude [m] standing for the gait's alpha."""
        return self.amplitude_map * self.gait.amplitude

    def control_oriented_gait(self, offsets=()) -> Gait:
        """The control-oriented gait [m] standing for the complex-model gait.

        Args:
            offsets: ``((t0, t1, phi_0 [rad]), ...)``: the complex model's joint
                offsets, mapped with the same multiplier as the amplitude.
        """
        k = self.amplitude_map
        sched = OffsetSchedule(tuple((float(a), float(b), k * float(d)) for a, b, d in offsets))
        return Gait(self.gait.pattern, self.joint_amplitude, self.gait.frequency,
                    self.gait.phase_shift, sched)


@dataclass(frozen=True)
class Schedule:
    """Gait-scheduled control-oriented coefficients (see the module docstring).

    Attributes:
        quantities: ``{pattern: {quantity: LogPolynomial}}`` for every pattern of
            :data:`~snakeocp.gaits.PATTERNS` and every quantity of :data:`QUANTITIES`.
        lambda_3: the fixed lambda_3 (eq. (40f) does not identify it).
        n_links: N.
        envelope: ``{pattern: {param: (lo, hi)}}`` in degrees.
        fixed: N, gains and complex-model variant of the envelope.
        metadata: design, validation, versions (free-form, JSON-serialisable).
        source: the file it was read from, for messages ('' when built in memory).
    """

    quantities: dict
    lambda_3: float = _PAPER.lambda_3
    n_links: int = 10
    envelope: dict = field(default_factory=lambda: json.loads(json.dumps(ENVELOPE)))
    fixed: dict = field(default_factory=lambda: dict(ENVELOPE_FIXED))
    metadata: dict = field(default_factory=dict)
    source: str = field(default="", compare=False, repr=False)

    def __post_init__(self):
        for pat in PATTERNS:
            if pat not in self.quantities:
                raise ValueError(f"a schedule needs every pattern {PATTERNS}; {pat!r} is missing")
            missing = set(QUANTITIES) - set(self.quantities[pat])
            unknown = set(self.quantities[pat]) - set(QUANTITIES) - set(OPTIONAL_QUANTITIES)
            if missing or unknown:
                raise ValueError(f"schedule for {pat!r}: missing {sorted(missing)}, unknown "
                                 f"{sorted(unknown)}; the quantities are {QUANTITIES}")
        unknown = set(self.quantities) - set(PATTERNS)
        if unknown:
            raise ValueError(f"unknown pattern(s) {sorted(unknown)}; allowed {PATTERNS}")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def constant(cls, params: ControlOrientedParams | None = None,
                 amplitude_map: float | dict = _PAPER_VALUES["amplitude_map"],
                 power_factor: float | dict = 1.0, **kw) -> "Schedule":
        """A schedule whose every quantity is constant (the paper's coefficients and
        pairing by default).

        Args:
            params: the coefficients (default the paper's for N = 10).
            amplitude_map: k [m/rad], one number or ``{pattern: k}``.
            power_factor: one number or ``{pattern: factor}``.
            **kw: further fields of :class:`Schedule` (envelope, fixed, metadata).
        """
        p = params or _PAPER
        pick = lambda v, pat: float(v[pat]) if isinstance(v, dict) else float(v)
        q = {}
        for pat in PATTERNS:
            vals = {"amplitude_map": pick(amplitude_map, pat), "c_t": p.c_t,
                    "c_n_excess": p.c_n - p.c_t, "mu_n": p.mu_n,
                    "lambda_1_ratio": p.lambda_1 / (1 + p.lambda_3),
                    "turning_gain": p.lambda_2 / p.lambda_1,
                    "power_factor": pick(power_factor, pat)}
            q[pat] = {k: LogPolynomial.constant(v) for k, v in vals.items()}
        return cls(q, p.lambda_3, p.n_links, **kw)

    # ------------------------------------------------------------------ evaluation
    def check_envelope(self, point: GaitPoint, *, n_links: int | None = None,
                       kp: float | None = None, kd: float | None = None,
                       warn: bool = True) -> list[str]:
        """What lies outside the envelope, as sentences naming the parameter, its
        value and the range (:func:`snakeocp.validity.check_schedule`), issued as
        :class:`EnvelopeWarning` unless ``warn`` is False.

        Args:
            point: the gait.
            n_links: N of the run, when known.
            kp: the run's k_p, when known.
            kd: the run's k_d, when known.
            warn: issue the warnings (else only return the sentences).
        """
        found = check_schedule(self, point, n_links=n_links, kp=kp, kd=kd)
        for w in found if warn else ():
            warnings.warn(w, stacklevel=3)
        return [w.message for w in found]

    def values(self, point: GaitPoint) -> dict:
        """``{quantity: value}`` at the gait (no envelope check).

        Args:
            point: the gait.
        """
        u = normalise(point, self.envelope)
        with np.errstate(over="ignore", under="ignore"):    # refused below, in words
            v = {q: float(poly(u)) for q, poly in self.quantities[point.pattern].items()}
        return checked_values(v, point, self.source)      # an overflow names the file

    def coefficients(self, point: GaitPoint, *, warn: bool = True) -> ScheduledCoefficients:
        """The coefficient set, amplitude map and power factor for ``point``.

        Args:
            point: the gait (:class:`GaitPoint`).
            warn: warn when the gait lies outside the envelope.
        """
        inside = not self.check_envelope(point, warn=warn)
        v = self.values(point)
        l3 = self.lambda_3
        params = ControlOrientedParams.paper(self.n_links).replace(
            c_t=v["c_t"], c_n=v["c_t"] + v["c_n_excess"], mu_n=v["mu_n"],
            lambda_1=v["lambda_1_ratio"] * (1 + l3),
            lambda_2=v["turning_gain"] * v["lambda_1_ratio"] * (1 + l3),
            lambda_3=l3)
        return ScheduledCoefficients(point, params, v["amplitude_map"], v["power_factor"],
                                     inside, v.get("turn_drag", 0.0))

    def at_bounds(self, n_grid: int = 9, tol: float = 1e-6) -> list[str]:
        """Quantities that reach (or pass) their :data:`BOUNDS` on a grid over the
        envelope, as sentences (empty: none).

        Args:
            n_grid: grid points per gait parameter.
            tol: relative distance to a bound that counts as on it.
        """
        out = []
        g = np.linspace(-1, 1, n_grid)
        u = np.array(list(itertools.product(g, g, g)))
        for pat in PATTERNS:
            for q, poly in self.quantities[pat].items():
                lo, hi = BOUNDS[q]
                vals = poly(u)
                if vals.min() <= lo * (1 + tol) or vals.max() >= hi * (1 - tol):
                    out.append(f"{pat} {q}: range [{vals.min():.4g}, {vals.max():.4g}] "
                               f"reaches the bounds [{lo:.4g}, {hi:.4g}]")
        return out

    # ------------------------------------------------------------------ file I/O
    def to_dict(self) -> dict:
        """The file's tables (:func:`~.schedule_file.schedule_to_dict`)."""
        return schedule_to_dict(self)

    def save(self, path) -> Path:
        """Write the schedule as TOML (``.toml``) or JSON (``.json``).

        Args:
            path: the file.
        """
        return write_table(self.to_dict(), path)

    @classmethod
    def from_dict(cls, d: dict, source: str = "schedule") -> "Schedule":
        """The schedule of :meth:`to_dict`; an unknown or missing key is an error
        (the ``metadata`` table is free-form).

        Args:
            d: the tables.
            source: where they come from (for messages).
        """
        parts = schedule_from_dict(d, source, quantities=QUANTITIES,
                                   fixed_keys=tuple(ENVELOPE_FIXED),
                                   gait_parameters=GAIT_PARAMETERS,
                                   optional_quantities=OPTIONAL_QUANTITIES)
        q = {pat: {name: LogPolynomial(*tc) for name, tc in parts["quantities"][pat].items()}
             for pat in parts["quantities"]}
        return cls(q, parts["lambda_3"], parts["n_links"], parts["envelope"], parts["fixed"],
                   parts["metadata"], source=source)

    @classmethod
    def load(cls, path) -> "Schedule":
        """Read a file written by :meth:`save` (strict: unknown keys are errors).

        Args:
            path: the file (.toml or .json).
        """
        return cls.from_dict(read_table(path), str(Path(path)))
