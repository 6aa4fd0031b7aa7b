"""Designs and reference runs of a gait-scheduled calibration, and its metrics.

* :class:`RunSpec`: a gait of the envelope with its turning schedule, in the
  complex model's units; :func:`training_design` (scrambled Sobol points and the
  corners of the envelope), :func:`heldout_design` (an independent seeded design:
  midpoints of the envelope's edges and Latin-hypercube points);
* :class:`Reference`: a run on the spec's grid and its means over ``[SETTLE, end]``;
* :func:`heading_error`: RMS of the difference of the one-period centred moving
  means of the unwrapped headings (issue 12 item 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..gaits import PATTERNS, Gait, JointPD, OffsetSchedule
from ..models import make_model
from ..params import paper_params
from ..simulate import simulate
from .scheduled_run import simulate_scheduled
from .schedule import ENVELOPE, ENVELOPE_FIXED, GAIT_PARAMETERS, GaitPoint

__all__ = ["SETTLE", "SAMPLES_PER_PERIOD", "RunSpec", "Reference", "training_design",
           "heldout_design", "reference_run", "offset_ratio", "run_gait", "period_mean",
           "heading_error"]

#: runs are compared after this time [s] (the start-up transient of both models)
SETTLE = 10.0
#: samples per gait period of every run
SAMPLES_PER_PERIOD = 32


@dataclass(frozen=True)
class RunSpec:
    """A gait and its turning schedule, in the complex model's units.

    Attributes:
        point: the gait.
        duration: the run's length [s] (rounded to whole periods).
        turns: ``((t0, t1, fraction), ...)``: ``phi_0 = fraction * alpha`` on
            ``[t0, t1)`` [s] (rounded to whole periods).
        name: a label.
    """

    point: GaitPoint
    duration: float
    turns: tuple = ()
    name: str = ""

    @property
    def period(self) -> float:
        return 2 * math.pi / self.point.frequency

    @property
    def periods(self) -> int:
        return max(2, int(round(self.duration / self.period)))

    def timepts(self) -> np.ndarray:
        return np.arange(self.periods * SAMPLES_PER_PERIOD + 1) * (self.period / SAMPLES_PER_PERIOD)

    def offsets(self) -> tuple:
        """``((t0, t1, phi_0 [rad]), ...)`` on whole periods."""
        T = self.period
        return tuple((round(a / T) * T, round(b / T) * T, f * self.point.amplitude)
                     for a, b, f in self.turns)

    def gait(self, multiplier: float | None = None) -> Gait:
        """The gait for the complex model (multiplier None) or for the control-oriented
        model (joint amplitude and offsets times ``multiplier`` [m/rad]).

        Args:
            multiplier: the amplitude map [m/rad], or None (the joint angles as they are).
        """
        k = 1.0 if multiplier is None else multiplier
        p = self.point
        return Gait(p.pattern, k * p.amplitude, p.frequency, p.phase_shift,
                    OffsetSchedule(tuple((a, b, k * d) for a, b, d in self.offsets())))

    def to_dict(self) -> dict:
        return {"name": self.name, "pattern": self.point.pattern, **{
            f"{k}_deg": v for k, v in self.point.degrees.items()},
            "duration_s": self.duration, "turns": [list(t) for t in self.turns],
            # what the run used: whole periods, the offsets in degrees of joint angle
            "t_final_s": self.periods * self.period, "dt_s": self.period / SAMPLES_PER_PERIOD,
            "offsets_deg": [[a, b, math.degrees(d)] for a, b, d in self.offsets()]}


def _scale(unit: np.ndarray, pattern: str) -> list[GaitPoint]:
    env = ENVELOPE[pattern]
    out = []
    for row in unit:
        vals = [env[p][0] + r * (env[p][1] - env[p][0]) for p, r in zip(GAIT_PARAMETERS, row)]
        out.append(GaitPoint.from_degrees(pattern, *vals))
    return out


def training_design(n_sobol: int = 32, seed: int = 0, corners: bool = True,
                    duration: float = 120.0, turn: tuple | None = None) -> list[RunSpec]:
    """The training design: per pattern ``n_sobol`` scrambled Sobol points (a power of
    2) and the 8 corners of the envelope; each run ``duration`` s. By default two
    turns like the paper's, switched on and off: ``+f1 alpha`` from 40 s and
    ``-f2 alpha`` from 80 s, each lasting ``d1, d2`` in ``[15, 20]`` s, ``f1, f2`` in
    ``[1/6, 1/4]`` (drawn per gait from ``seed``); or one given turn. The layout is
    the held-out runs' (:func:`heldout_design`): eq. (40) cannot slow down in a turn
    as the complex model does (docs/calibration.md), so a run's mean speed depends
    on how long it turns, and the training runs turn for as long.

    Args:
        n_sobol: Sobol points per pattern (a power of 2).
        seed: the scrambling seed (pattern j uses ``seed + j``) and the seed of the
            turns' fractions and lengths.
        corners: add the 8 corners of the envelope.
        duration: each run's length [s] (at least 105 s for the default turns).
        turn: ``(t0, t1, fraction)`` of one turn for every run, or None (the two
            turns above).
    """
    from scipy.stats import qmc

    if turn is None and duration < 105.0:
        raise ValueError(f"the default training turns end by 100 s; duration = {duration} s")
    rng = np.random.default_rng([seed, 12])
    specs = []
    for j, pat in enumerate(PATTERNS):
        unit = qmc.Sobol(3, scramble=True, seed=seed + j).random(n_sobol)
        if corners:
            unit = np.vstack([unit, np.array(list(np.ndindex(2, 2, 2)), dtype=float)])
        for i, p in enumerate(_scale(unit, pat)):
            if turn is None:
                f1, f2 = rng.uniform(1 / 6, 1 / 4, 2)
                d1, d2 = rng.uniform(15.0, 20.0, 2)
                turns = ((40.0, 40.0 + float(d1), float(f1)), (80.0, 80.0 + float(d2), -float(f2)))
            else:
                turns = (tuple(turn),)
            specs.append(RunSpec(p, duration, turns, f"train-{pat}-{i}"))
    return specs


def heldout_design(seed: int = 12, n_interior: int = 2, duration: float = 120.0) -> list[RunSpec]:
    """The held-out design, independent of the training one: per pattern 6 midpoints of
    the envelope's edges (alternating sets) and ``n_interior`` Latin-hypercube points;
    each run ``duration`` s with a turn ``+f1 alpha`` on ``[40, 58) s`` and ``-f2 alpha``
    on ``[80, 97) s``, ``f1, f2`` in ``[1/6, 1/4]`` drawn from ``seed``.

    Args:
        seed: the seed of the Latin hypercube and of the offset fractions.
        n_interior: Latin-hypercube points per pattern (in the inner 70 % of each range).
        duration: each run's length [s].
    """
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    edges = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for c in np.ndindex(2, 2):
            e = np.zeros(3)
            e[axis] = 0.5
            e[others[0]], e[others[1]] = c
            edges.append(e)
    specs = []
    for j, pat in enumerate(PATTERNS):
        pick = [edges[i] for i in range(j, 12, 2)]
        lhs = qmc.LatinHypercube(3, seed=seed + j).random(n_interior)
        unit = np.vstack([np.array(pick), 0.15 + 0.7 * lhs])
        for i, p in enumerate(_scale(unit, pat)):
            f1, f2 = rng.uniform(1 / 6, 1 / 4, 2)
            specs.append(RunSpec(p, duration, ((40.0, 58.0, float(f1)), (80.0, 97.0, -float(f2))),
                                 f"heldout-{pat}-{i}"))
    return specs


@dataclass(frozen=True, eq=False)
class Reference:
    """A reference run on the spec's grid: time, heading, forward velocity, joint
    coordinates, actuator power, and its means over ``[SETTLE, end]``."""

    spec: RunSpec
    t: np.ndarray
    heading: np.ndarray
    forward_velocity: np.ndarray
    joints: np.ndarray
    power: np.ndarray

    @property
    def window(self) -> tuple[float, float]:
        return (float(min(SETTLE, 0.5 * self.t[-1])), float(self.t[-1]))

    @property
    def mean_speed(self) -> float:
        return _mean(self.t, self.forward_velocity, self.window)

    @property
    def mean_power(self) -> float:
        return _mean(self.t, self.power, self.window)


def _mean(t, y, window) -> float:
    m = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    return float(np.trapezoid(y[m], t[m]) / (t[m][-1] - t[m][0]))


def run_gait(model, spec: RunSpec, params, multiplier, turn_drag: float = 0.0) -> Reference:
    """The run of ``spec`` on its grid as a :class:`Reference`.

    Args:
        model: the model.
        spec: the run.
        params: the model's parameters (None: its preset).
        multiplier: the amplitude map [m/rad] for a model whose joints are not
            angles, or None (joint angles as they are).
        turn_drag: kappa of the offset-dependent c_t
            (:func:`~.scheduled_run.simulate_scheduled`; 0: constant coefficients).
    """
    pd = JointPD(ENVELOPE_FIXED["kp"], ENVELOPE_FIXED["kd"], "acceleration")
    if turn_drag:
        tr = simulate_scheduled(model, spec.gait(multiplier), pd, timepts=spec.timepts(),
                                params=params, turn_drag=turn_drag, solver="idas")
    else:
        tr = simulate(model, spec.gait(multiplier), pd, solver="idas", timepts=spec.timepts(),
                      params=params)
    return Reference(spec, tr.t, np.unwrap(tr.heading), tr.forward_velocity,
                     tr.joint_coordinates, tr.power)


def offset_ratio(spec: RunSpec, t) -> np.ndarray:
    """``r = phi_0 / alpha`` commanded at the times ``t`` (the offsets hold on ``[t0, t1)``).

    Args:
        spec: the run.
        t: times [s].
    """
    t = np.asarray(t, dtype=float)
    r = np.zeros_like(t)
    for a, b, d in spec.offsets():
        r[(t >= a) & (t < b)] = d / spec.point.amplitude
    return r


def reference_run(spec: RunSpec, n_links: int = 10, model=None) -> Reference:
    """The complex model's run of ``spec`` (the paper's complex model).

    Args:
        spec: the run.
        n_links: N.
        model: the complex model (built once by the caller), or None.
    """
    model = model or make_model("complex", paper_params("complex", n_links))
    return run_gait(model, spec, None, None)


def period_mean(t: np.ndarray, y: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """One-period centred moving mean of ``y`` on its uniform grid (trapezoid): the
    times where the whole window lies in the run, and the means there.

    Args:
        t: sample times (uniform grid, a whole number of samples per period) [s].
        y: the samples.
        period: the window [s].
    """
    h = t[1] - t[0]
    n = int(round(period / h))
    w = np.ones(n + 1)
    w[0] = w[-1] = 0.5
    w /= n
    return t[n // 2: len(t) - n + n // 2], np.convolve(y, w, mode="valid")


def heading_error(t: np.ndarray, theta: np.ndarray, theta_ref: np.ndarray, period: float,
                  start: float = 0.0) -> float:
    """RMS over the run (from ``start``) of the difference of the one-period centred
    moving means of the unwrapped headings [rad] (issue 12 item 4).

    Args:
        t: sample times [s] (uniform).
        theta: the heading of the model [rad].
        theta_ref: the reference heading [rad] (the complex model's mean link angle).
        period: the gait period [s].
        start: the RMS is taken from this time [s] (at most half the run; default
            the whole run, from the first full window).
    """
    tc, a = period_mean(t, np.unwrap(theta), period)
    _, b = period_mean(t, np.unwrap(theta_ref), period)
    m = tc >= min(start, 0.5 * tc[-1])
    return float(np.sqrt(np.mean((a[m] - b[m]) ** 2)))
