"""Fit the control-oriented coefficients to reference runs by multiple shooting.

Problem. For the training gaits ``j`` of a :class:`~.data.CalibrationData`, find
log-coefficients ``z`` (``c = c_paper * exp(z)`` for each free coefficient of
``c_t, c_n, mu_n, lambda_1, lambda_2, lambda_3`` and, optionally, the amplitude
map ``k`` [m/rad]; the layout is :class:`~.parameterisation.Parameterisation`)
that minimise

    cost = (1/n) sum_j sum_k | W A_j (y_j(t_k) - y_j^ref(t_k)) |^2

where ``y = [pdot_x, pdot_y, theta]`` are the CM velocities in the global frame
and the orientation, ``W = diag(1/sigma_v, 1/sigma_v, 1/sigma_theta)``, ``n``
the number of compared samples (all but the first gait period) and ``A_j``
acts per channel. With ``filter="heading"`` (the default) the orientation is
compared as its trailing average over one gait period and the velocities as
they are: the complex model's orientation is the mean link angle, which
oscillates at the gait frequency while eq. (40f) has no such oscillation for
lateral undulation, but the velocity oscillation is the sideways swing of the
CM, which both models have and which pins the amplitude map (with every
channel averaged, ``filter="all"``, the amplitude map and c_n, mu_n, lambda_2
are nearly interchangeable: small joint motion with large coefficients gives
the same mean motion). ``filter="none"`` compares everything as it is.

Transcription (:mod:`~.shooting`): the joint motion under the PD law (41) is
known in closed form, the body states are integrated by RK4 between shooting
nodes, one node per sample. IPOPT (through :func:`snakeocp.nlp.solve_nlp`, with
:data:`FIT_OPTIONS`) solves the NLP with exact first and second derivatives:
the constraint Jacobian and the Hessian of the Lagrangian are assembled from
one interval's and one sample's derivatives, compiled
(:mod:`~.derivatives`), the same matrices as CasADi's AD on the whole graph.

Failure. A fit that does not converge raises
:class:`~snakeocp.status.SolveFailure` (``raise_on_failure=True``, the
package's default) whose ``result`` is the :class:`CalibrationResult` at the
kept iterate; with ``raise_on_failure=False`` that result is returned, its
``status`` and ``message`` say what happened.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..models import cached_model
from ..nlp import Kept, NlpOptions, NlpOutcome, solve_nlp
from ..params import ControlOrientedParams
from ..status import RAISE_ON_FAILURE, Status, check_result
from .data import CalibrationData
from .parameterisation import (AMPLITUDE_MAP_MODES, COEFFICIENTS, PAPER_AMPLITUDE_MAP,
                               Parameterisation, per_pattern)
from .shooting import FILTERS, CalibrationProblem, FitWeights
from .._repr import compact_repr

__all__ = ["fit", "check_coefficients", "DEFAULT_FREE", "FIT_OPTIONS", "MAX_BOUND_FACTOR",
           "CalibrationResult"]

#: the largest ``bound_factor``: each fitted quantity, ``value = paper exp(z)``, keeps
#: ``|z| <= log(bound_factor)``, so 100 allows two decades either side of the paper's
#: value (the default, 30, 1.5); beyond it the amplitude exponent gamma may pass 100
#: and the map ``k (alpha/alpha_ref)^(gamma - 1)`` overflow at the envelope's 30 deg
#: (gamma = 1000 does), and 1e300 let the coefficients reach 1e300 times the paper's
MAX_BOUND_FACTOR = 100.0

#: the coefficients fitted by default: eq. (40f) reads
#: ``(1 + lambda_3) thetadd + lambda_1 thetad = lambda_2/(N-1) v_t ebar^T phi`` and
#: theta feeds back into nothing else, so only ``lambda_1/(1+lambda_3)`` and
#: ``lambda_2/(1+lambda_3)`` can be identified from any motion: lambda_3 is kept
#: at its start value unless asked for
DEFAULT_FREE = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2")

#: IPOPT settings of the fit: a tight tolerance (the optimum is compared across
#: starts to 1e-6) and the adaptive barrier, 200 iterations at most; an iterate
#: counts as feasible when it meets the model equations to 1e-6
FIT_OPTIONS = NlpOptions(max_iter=200, tol=1e-10, mu_strategy="adaptive", feasible_tol=1e-6)


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """The outcome of :func:`fit`.

    Attributes:
        coefficients: c_t, c_n, mu_n, lambda_1, lambda_2, lambda_3 (free fitted,
            the others as fixed).
        amplitude_map: joint-displacement amplitude per joint-angle amplitude at
            alpha_ref = 13.9 deg, per pattern [m/rad].
        amplitude_exponent: gamma per pattern: the control-oriented amplitude is
            ``k alpha_ref (alpha/alpha_ref)^gamma`` (gamma = 1: a linear map).
        free: the names of the fitted quantities (coefficients and maps).
        status: :class:`~snakeocp.status.Status` of the fit.
        message: what happened, in words (IPOPT's status, what was kept).
        ipopt_status: IPOPT's return status word.
        iterations: IPOPT iterations.
        cost: training cost at the returned coefficients (mean weighted squared
            error per sample, dimensionless).
        start_cost: training cost at the start.
        z: log(value / paper value) of the free quantities.
        wall_time: seconds.
        kept: which iterate the fields hold (:class:`~snakeocp.nlp.Kept`).
        problem: the :class:`~.shooting.CalibrationProblem` (for costs and
            sensitivities).
        nodes: the node states of the kept iterate.
        settings: the options the fit ran with.
    """

    __repr__ = compact_repr

    coefficients: dict
    amplitude_map: dict
    amplitude_exponent: dict
    free: tuple[str, ...]
    status: Status
    message: str
    ipopt_status: str
    iterations: int
    cost: float
    start_cost: float
    z: np.ndarray
    wall_time: float
    kept: Kept
    problem: CalibrationProblem
    nodes: np.ndarray
    settings: dict

    @property
    def success(self) -> bool:
        """The fit converged (``status`` is SUCCESS)."""
        return self.status.ok

    @property
    def at_bound(self) -> list[str]:
        """The fitted quantities that ended on their bound (a factor ``bound_factor``
        from the paper's value): the data push them further than allowed."""
        lim = math.log(self.settings.get("bound_factor", 30.0))
        return [n for n, zi in zip(self.free, self.z) if abs(abs(zi) - lim) < 1e-5]

    def params(self) -> ControlOrientedParams:
        return self.problem.layout.base.replace(**self.coefficients)

    def amplitude_map_value(self):
        """One number when the map is shared (or all patterns agree), else the dict."""
        vals = set(round(v, 15) for v in self.amplitude_map.values())
        if len(vals) == 1:
            return next(iter(self.amplitude_map.values()))
        return dict(self.amplitude_map)

    def coefficient_table(self) -> dict:
        """The table of a coefficient file (:func:`snakeocp.coefficients.save_coefficient_file`):
        the six coefficients, and the fitted amplitude map and exponents under the
        keys ``amplitude_map`` (one for every pattern) or ``amplitude_map_<pattern>``,
        ``amplitude_exponent[_<pattern>]`` (read back by
        :func:`~.report.amplitude_map_from_file`)."""
        table = dict(self.coefficients)
        mode = self.settings["amplitude_map_mode"]
        if mode == "fixed":
            return table
        kv = self.amplitude_map_value()
        if isinstance(kv, dict):
            table.update({f"amplitude_map_{pat}": v for pat, v in kv.items()})
        else:
            table["amplitude_map"] = kv
        if self.problem.layout.amplitude_power:
            ge = self.amplitude_exponent
            if mode == "per-pattern":
                table.update({f"amplitude_exponent_{pat}": v for pat, v in ge.items()})
            else:
                table["amplitude_exponent"] = next(iter(ge.values()))
        return table


# ----------------------------------------------------------------- checks
def _check_values(values: dict, what: str) -> dict:
    out = {}
    for name, v in values.items():
        if name not in COEFFICIENTS:
            raise ValueError(f"unknown coefficient {name!r}; allowed: {list(COEFFICIENTS)}")
        v = float(v)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"coefficient {name} {what} must be a finite number > 0 (the fit "
                             f"keeps every coefficient positive), got {v!r}")
        out[name] = v
    return out


def check_coefficients(free=(), fixed=None) -> None:
    """Raise ValueError if a name is not a coefficient or a fixed value is not > 0
    (what :func:`fit` checks first; callers may check before generating data).

    Args:
        free: names of the coefficients to fit.
        fixed: ``{name: value}`` of held coefficients, or None.
    """
    for name in free:
        if name not in COEFFICIENTS:
            raise ValueError(f"unknown free coefficient {name!r}; allowed: {list(COEFFICIENTS)}")
    if len(set(free)) != len(tuple(free)):
        raise ValueError(f"free coefficients given twice: {list(free)}")
    _check_values(dict(fixed or {}), "fixed value")


def _check_settings(amplitude_map, amplitude_power, filter, substeps, bound_factor,
                    hessian) -> None:
    if amplitude_map not in AMPLITUDE_MAP_MODES:
        raise ValueError(f"amplitude_map must be one of {AMPLITUDE_MAP_MODES}, "
                         f"got {amplitude_map!r}")
    if amplitude_power and amplitude_map == "fixed":
        raise ValueError("amplitude_power needs a fitted amplitude map ('shared' or "
                         "'per-pattern')")
    if filter not in FILTERS:
        raise ValueError(f"filter must be one of {FILTERS}, got {filter!r}")
    if int(substeps) != substeps or not 1 <= substeps <= 1000:
        raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
    if not 1 < bound_factor <= MAX_BOUND_FACTOR:                  # NaN fails too
        raise ValueError(f"bound_factor must be in (1, {MAX_BOUND_FACTOR:g}], "
                         f"got {bound_factor!r}")
    if hessian not in ("gauss-newton", "exact"):
        raise ValueError(f"hessian must be 'gauss-newton' or 'exact', got {hessian!r}")


def _training_runs(data: CalibrationData, gaits):
    if not isinstance(data, CalibrationData):
        raise ValueError("data must be a CalibrationData (see generate_data or from_netcdf)")
    runs = data.select("train") if gaits is None else data.select(None, gaits)
    if not runs:
        raise ValueError("the gait set to fit is empty: the data hold no training gaits"
                         if gaits is None else "the gait set to fit is empty (gaits=[])")
    for r in runs:
        r.check_finite()
    return runs


def _layout(runs, base: ControlOrientedParams, free, start, fixed, amplitude_map,
            amplitude_map_start, amplitude_power) -> Parameterisation:
    """The decision-vector layout: free and held values, start map (all checked)."""
    free = tuple(free)
    check_coefficients(free, fixed)
    if start is None:
        start_vals = base.coefficients()
    elif isinstance(start, ControlOrientedParams):
        start_vals = start.coefficients()
    else:
        start_vals = {**base.coefficients(), **dict(start)}
    values = _check_values(start_vals, "start value")
    if fixed:
        values.update(_check_values(dict(fixed), "fixed value"))
        free = tuple(n for n in free if n not in fixed)
    patterns = tuple(sorted({r.spec.pattern for r in runs}))
    kstart = {pat: per_pattern(amplitude_map_start, pat, PAPER_AMPLITUDE_MAP)
              for pat in patterns}
    for pat, k in kstart.items():
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"amplitude_map_start for {pat} must be > 0 m/rad, got {k!r}")
    if not free and amplitude_map == "fixed":
        raise ValueError("nothing to fit: every coefficient is fixed and amplitude_map='fixed'")
    return Parameterisation(free, values, patterns, amplitude_map, kstart, base,
                            bool(amplitude_power))


def _fit_options(options, max_iter, tol, verbose) -> NlpOptions:
    changes = {}
    if max_iter is not None:
        changes["max_iter"] = max_iter
    if tol is not None:
        changes["tol"] = tol
    if verbose:
        changes.update(print_level=5, print_time=True)
    return dataclasses.replace(options or FIT_OPTIONS, **changes)


# ----------------------------------------------------------------- the solve
def _gauss_newton_hessian(b: dict, xvar) -> ca.Function:
    """``J_r^T J_r / n`` (upper triangle) as IPOPT's Hessian of the Lagrangian."""
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", b["g"].shape[0])
    Jr = ca.jacobian(b["r"], xvar)
    H = ca.triu(lam_f * ca.mtimes(Jr.T, Jr) / b["n_cols"])
    return ca.Function("nlp_hess_l", [xvar, ca.MX.sym("p", 0), lam_f, lam_g], [H],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def _solve(problem: CalibrationProblem, z0, w0, bound_factor: float, hessian: str,
           options: NlpOptions, partial=None):
    """IPOPT on the shooting NLP from ``(z0, w0)``: ``(outcome, cost Function)``;
    ``partial(outcome, cost Function)`` builds the result of the iterate kept so far."""
    b = problem.build()
    nz, nw = z0.size, w0.size
    xvar = ca.vertcat(b["z"], b["w"])
    structured = problem.derivatives()          # f = cost / 2 and g, with their derivatives
    extra = structured.options()
    if hessian == "gauss-newton":
        extra["hess_lag"] = _gauss_newton_hessian(b, xvar)
    bound = math.log(bound_factor)
    lbx = np.concatenate([np.full(nz, -bound), np.full(nw, -np.inf)])
    ubx = np.concatenate([np.full(nz, bound), np.full(nw, np.inf)])
    cost_fn = ca.Function("c", [xvar], [b["cost"]])
    outcome = solve_nlp(structured.nlp(), np.concatenate([z0, w0]), options=options,
                        lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0, casadi_options=extra,
                        name="calibration", partial=partial and (lambda out: partial(out, cost_fn)))
    return outcome, cost_fn


def _result(problem: CalibrationProblem, outcome: NlpOutcome, cost_fn, start_cost: float,
            settings: dict, wall_time: float) -> CalibrationResult:
    nz = problem.layout.size
    zs, ws = outcome.x[:nz], outcome.x[nz:]
    coeffs, kmap, gmap = problem.layout.unpack(zs)
    message = (f"fit converged: {outcome.message}" if outcome.status.ok else
               f"the fit did not converge: {outcome.message}; the coefficients are "
               f"those of that iterate, not an optimum")
    return CalibrationResult(coeffs, kmap, gmap, problem.theta_names, outcome.status,
                             message, outcome.return_status, outcome.iterations,
                             float(cost_fn(outcome.x)), start_cost, zs, wall_time,
                             outcome.kept, problem, ws, settings)


def fit(data: CalibrationData, *, free=DEFAULT_FREE, start=None, fixed=None,
        amplitude_map: str = "shared", amplitude_map_start=None,
        amplitude_power: bool = False, gaits=None,
        weights: FitWeights | None = None, filter: str = "heading", substeps: int = 2,
        hessian: str = "exact", bound_factor: float = 30.0,
        options: NlpOptions | None = None, max_iter: int | None = None,
        tol: float | None = None, verbose: bool = False,
        raise_on_failure: bool = RAISE_ON_FAILURE) -> CalibrationResult:
    """Fit the control-oriented coefficients to ``data``'s training runs.

    Args:
        data: reference runs (:class:`~.data.CalibrationData`).
        free: the coefficients to fit (a subset of :data:`COEFFICIENTS`; default
            :data:`DEFAULT_FREE`, all but lambda_3, which eq. (40f) cannot
            separate from lambda_1 and lambda_2).
        start: start values (a dict or :class:`ControlOrientedParams`; default the
            paper's); for coefficients not in ``free`` these are the fixed values.
        fixed: ``{name: value}`` fixed coefficients (removed from ``free``); values
            must be > 0.
        amplitude_map: ``"shared"`` (one k for all gaits, fitted), ``"per-pattern"``
            (one k per pattern, fitted) or ``"fixed"`` (k = ``amplitude_map_start``).
        amplitude_map_start: start (or fixed) value of k [m/rad], a number or
            ``{pattern: k}`` (default 0.043 m / 13.9 deg, the paper's pairing).
        amplitude_power: also fit an exponent gamma (per map): the amplitude is
            ``k alpha_ref (alpha/alpha_ref)^gamma`` with alpha_ref = 13.9 deg
            (default False: gamma = 1, a linear map).
        gaits: names of the runs to fit (default every ``train`` run).
        weights: residual scales (:class:`FitWeights`).
        filter: ``"heading"`` (period-mean orientation, velocities as they are;
            default), ``"all"`` (period means of every channel) or ``"none"``.
        substeps: RK4 steps per sample interval (>= 1).
        hessian: ``"exact"`` (default: the exact Hessian of the Lagrangian) or
            ``"gauss-newton"`` (``J_r^T J_r`` from the exact residual Jacobian; cheap
            per iteration but, without the continuity constraints' curvature,
            IPOPT's steps from a poor start go astray).
        bound_factor: every fitted quantity stays within this factor of the
            paper's value (in (1, :data:`MAX_BOUND_FACTOR`]; a value on a bound is
            reported).
        options: IPOPT settings (:class:`~snakeocp.nlp.NlpOptions`; default
            :data:`FIT_OPTIONS`).
        max_iter, tol: shorthands replacing ``options.max_iter`` and ``options.tol``.
        verbose: print IPOPT's log (on stdout; keep off with ``--json``).
        raise_on_failure: raise :class:`~snakeocp.status.SolveFailure` (carrying the
            result) when the fit does not converge; else return the result.
    """
    runs = _training_runs(data, gaits)
    _check_settings(amplitude_map, amplitude_power, filter, substeps, bound_factor, hessian)
    options = _fit_options(options, max_iter, tol, verbose)
    weights = weights or FitWeights()
    base = ControlOrientedParams.paper(data.n_links)
    layout = _layout(runs, base, free, start, fixed, amplitude_map, amplitude_map_start,
                     amplitude_power)
    model = cached_model("control-oriented", data.n_links)
    problem = CalibrationProblem(model, runs, layout, weights, filter, int(substeps),
                                 data.samples_per_period)
    wall0 = time.perf_counter()
    z0 = layout.pack(layout.values, layout.amplitude_start)
    w0 = problem.simulate_nodes(z0)
    if not np.all(np.isfinite(w0)) or np.max(np.abs(w0), initial=0.0) > 1e6:
        raise ValueError("the control-oriented model diverges at the start coefficients; "
                         "start closer to a physical value")
    settings = {"free": list(layout.names),
                "fixed": {n: layout.values[n] for n in COEFFICIENTS if n not in layout.free},
                "amplitude_map_mode": amplitude_map, "gaits": [r.spec.name for r in runs],
                "weights": {"velocity": weights.velocity, "heading": weights.heading},
                "filter": filter, "substeps": int(substeps), "hessian": hessian,
                "bound_factor": float(bound_factor),
                "samples_per_period": data.samples_per_period,
                "max_iter": int(options.max_iter), "tol": options.tol,
                "n_variables": int(z0.size + w0.size),
                "n_constraints": int(problem.build()["g"].shape[0])}

    def partial(out, cost_fn):          # a hard stop's result (start cost not computed)
        return _result(problem, out, cost_fn, math.nan, settings, time.perf_counter() - wall0)

    outcome, cost_fn = _solve(problem, z0, w0, bound_factor, hessian, options, partial)
    start_cost = float(cost_fn(np.concatenate([z0, w0])))
    result = _result(problem, outcome, cost_fn, start_cost, settings,
                     time.perf_counter() - wall0)
    return check_result(result, raise_on_failure)
