"""Fitting a :class:`~.schedule.Schedule`: design, reference runs, two-stage fit, validation.

This first version fits in **two stages** (not one joint NLP):

1. *Per gait* (:mod:`.schedule_stage1`). For every gait of a space-filling
   training design (scrambled Sobol points over the envelope, plus its
   corners; 120 s runs with two turns like the held-out runs') the reference
   model runs once; then the amplitude map k, ``lambda_1/(1+lambda_3)`` and
   ``lambda_2/(1+lambda_3)`` are found so that the control-oriented model
   (c_t, c_n, mu_n held at the base values: finding 3 of docs/calibration.md,
   they are nearly interchangeable with the map) matches the reference's
   period-mean heading and forward velocity over the whole run and its mean
   speed (bounded least squares on a compiled RK4 simulation of the reduced
   closed loop). The power factor is the ratio of the mean actuator powers.
2. *Smooth regression.* Each log-quantity is a polynomial of total degree 0, 1
   to 3 in the normalised gait parameters, one per pattern, its degree chosen by
   leave-one-out cross-validation (exact, from the hat matrix).

The metrics (:func:`heading_error`, mean speed and mean power over ``[10 s, end]``)
are those of issue 12 item 4.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Callable

import numpy as np

from ..gaits import PATTERNS
from ..models import make_model
from ..params import ControlOrientedParams, paper_params
from .schedule import (BOUNDS, OPTIONAL_QUANTITIES, QUANTITIES, GaitPoint, LogPolynomial,
                       Schedule, monomials, normalise)
from .schedule_design import (Reference, RunSpec, heading_error, heldout_design,
                              period_mean, reference_run, run_gait, training_design)
from .schedule_stage1 import MAP_AND_TURNING, GaitFit, fit_gait

#: what stage 1 fits per gait by default: the map, the two turning values and
#: kappa, the offset-dependent tangential drag (:mod:`.scheduled_run`)
STAGE1_FREE = MAP_AND_TURNING + ("turn_drag",)

__all__ = ["GaitFit", "fit_gait", "fit_schedule", "constant_schedule", "evaluate", "validate",
           "calibrate_schedule", "RunSpec", "Reference", "training_design", "heldout_design",
           "reference_run", "heading_error", "axis_sweep", "leave_one_out_values",
           "training_leave_one_out"]


def _loo_residuals(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares coefficients and each point's leave-one-out residual (hat matrix):
    ``y_i`` minus the fit without point ``i`` at it."""
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    H = X @ np.linalg.pinv(X)
    return coef, (y - X @ coef) / np.maximum(1 - np.diag(H), 1e-12)


def _loo(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares coefficients and the leave-one-out RMS error (hat matrix)."""
    coef, r = _loo_residuals(X, y)
    return coef, float(np.sqrt(np.mean(r ** 2)))


def fit_schedule(fits: list[GaitFit], base: ControlOrientedParams | None = None,
                 degrees=(0, 1, 2, 3), *, metadata: dict | None = None,
                 held: dict | None = None) -> tuple[Schedule, dict]:
    """Stage 2: per pattern and quantity, the log-polynomial of the degree with the
    smallest leave-one-out error among those that keep the quantity inside its
    :data:`~.schedule.BOUNDS` over the envelope (a degree needs at least twice as
    many gaits as terms). Returns the schedule and ``{pattern: {quantity: {degree:
    loo}}}``.

    Args:
        fits: the per-gait fits of stage 1 (both patterns).
        base: the held coefficients (lambda_3, N).
        degrees: the candidate total degrees.
        metadata: the schedule's metadata.
        held: ``{pattern: {quantity: (LogPolynomial, {degree: loo})}}`` taken as
            they are instead of fitted.
    """
    base = base or ControlOrientedParams.paper(10)
    quantities, cv = {}, {}
    for pat in PATTERNS:
        pf = [f for f in fits if f.spec.point.pattern == pat]
        if not pf:
            raise ValueError(f"stage 2 needs per-gait fits of every pattern; none for {pat!r}")
        U = np.array([normalise(f.spec.point) for f in pf])
        quantities[pat], cv[pat] = {}, {}
        optional = [q for q in OPTIONAL_QUANTITIES if all(f.values.get(q, 0) > 0 for f in pf)]
        keep = (held or {}).get(pat, {})
        for q in (*QUANTITIES, *(o for o in optional if o not in keep), *keep):
            if q in keep:
                quantities[pat][q], cv[pat][q] = keep[q]
                continue
            y = np.log([f.values[q] for f in pf])
            best, scores = None, {}
            for d in degrees:
                terms = monomials(d)
                if len(pf) < 2 * len(terms) and d > 0:
                    continue
                coef, loo = _loo(LogPolynomial.basis(terms, U), y)
                scores[d] = loo
                if d > 0 and not _inside_bounds(q, LogPolynomial(terms, tuple(coef))):
                    continue
                if best is None or loo < best[0] * (1 - 1e-9) - 1e-12:
                    best = (loo, terms, coef)
            quantities[pat][q] = LogPolynomial(best[1], tuple(best[2]))
            cv[pat][q] = scores
    meta = dict(metadata or {})
    meta.setdefault("cross_validation_loo_rms_log", {
        pat: {q: {str(d): v for d, v in s.items()} for q, s in cv[pat].items()} for pat in cv})
    return Schedule(quantities, base.lambda_3, base.n_links, metadata=meta), cv


def _inside_bounds(quantity: str, poly: LogPolynomial, n_grid: int = 9) -> bool:
    """``poly`` stays inside the quantity's bounds on an ``n_grid^3`` grid over the
    envelope (as :meth:`~.schedule.Schedule.at_bounds` checks)."""
    g = np.linspace(-1, 1, n_grid)
    v = poly(np.array(np.meshgrid(g, g, g)).reshape(3, -1).T)
    lo, hi = BOUNDS[quantity]
    return bool(v.min() > lo * (1 + 1e-6) and v.max() < hi * (1 - 1e-6))


def constant_schedule(fits: list[GaitFit], base: ControlOrientedParams | None = None) -> Schedule:
    """The constant fit for comparison: degree 0 (a geometric mean over the
    pattern's training gaits) for every quantity, and no offset-dependent c_t
    (constant coefficients).

    Args:
        fits: the per-gait fits of stage 1.
        base: the held coefficients.
    """
    s = fit_schedule(fits, base, degrees=(0,))[0]
    return dataclasses.replace(s, quantities={
        pat: {q: v for q, v in s.quantities[pat].items() if q in QUANTITIES} for pat in PATTERNS})


def evaluate(schedule: Schedule, ref: Reference, *, model=None, warn: bool = False) -> dict:
    """The control-oriented model under ``schedule`` against ``ref``: mean-speed error
    [%], mean-power error [%] (control-oriented power times the power factor) and
    heading error [deg].

    Args:
        schedule: the coefficients.
        ref: the reference run.
        model: the control-oriented model (built once by the caller), or None.
        warn: warn when the gait lies outside the schedule's envelope.
    """
    sc = schedule.coefficients(ref.spec.point, warn=warn)
    model = model or make_model("control-oriented", sc.params)
    co = run_gait(model, ref.spec, sc.params, sc.amplitude_map, sc.turn_drag)
    return {"speed_error_percent": 100 * (co.mean_speed / ref.mean_speed - 1),
            "power_error_percent": 100 * (sc.power_factor * co.mean_power / ref.mean_power - 1),
            "heading_error_deg": math.degrees(heading_error(co.t, co.heading, ref.heading,
                                                            ref.spec.period)),
            "speed_m_s": co.mean_speed, "power_w": sc.power_factor * co.mean_power}


def validate(schedules: dict, refs: list[Reference], *, model=None,
             progress: Callable[[str], None] | None = None) -> dict:
    """``{"heldout": [...], "summary": {...}}`` for every schedule of ``schedules``
    (``{label: Schedule}``) on the reference runs ``refs``.

    Args:
        schedules: ``{label: Schedule}``.
        refs: the held-out reference runs.
        model: the control-oriented model, or None.
        progress: called with a line per gait, or None.
    """
    model = model or make_model("control-oriented", ControlOrientedParams.paper(10))
    rows = []
    for i, ref in enumerate(refs):
        row = {**ref.spec.to_dict(), "window_s": list(ref.window),
               "complex_speed_m_s": ref.mean_speed,
               "complex_heading_range_deg": math.degrees(float(np.ptp(
                   period_mean(ref.t, ref.heading, ref.spec.period)[1]))),
               "complex_power_w": ref.mean_power}
        for label, s in schedules.items():
            row[label] = evaluate(s, ref, model=model)
        rows.append(row)
        if progress:
            progress(f"validate {i + 1}/{len(refs)} {ref.spec.name}: " + ", ".join(
                f"{lab} {row[lab]['speed_error_percent']:+.1f} % / "
                f"{row[lab]['heading_error_deg']:.2f} deg / "
                f"{row[lab]['power_error_percent']:+.1f} %"
                for lab in schedules))
    return {"heldout": rows, "summary": {lab: _summary([r[lab] for r in rows])
                                         for lab in schedules}}


def _summary(errors: list[dict]) -> dict:
    """Largest and mean errors of :func:`evaluate`'s results, and how many are within
    issue 12's acceptance (3 % speed, 2 deg heading, 5 % power)."""
    get = lambda key: np.array([abs(e[key]) for e in errors])
    sp, hd, pw = get("speed_error_percent"), get("heading_error_deg"), get("power_error_percent")
    return {"max_abs_speed_error_percent": float(sp.max()),
            "max_heading_error_deg": float(hd.max()),
            "max_abs_power_error_percent": float(pw.max()),
            "mean_abs_speed_error_percent": float(sp.mean()),
            "mean_heading_error_deg": float(hd.mean()),
            "mean_abs_power_error_percent": float(pw.mean()),
            "within_acceptance": int(np.sum((sp <= 3) & (hd <= 2) & (pw <= 5)))}


def leave_one_out_values(fits: list[GaitFit], schedule: Schedule,
                         first: list[GaitFit] | None = None) -> list[dict]:
    """Stage 2 left one out: for each training gait, ``{quantity: value}`` of the
    schedule's polynomials (the same terms) fitted to the other gaits of its pattern
    (exact, from the hat matrix). The turn drag is fitted to ``first``'s values (the
    first pass of stage 1, where kappa is free), the rest to ``fits``'.

    Args:
        fits: the per-gait values the schedule was regressed on.
        schedule: the fitted schedule (its terms are kept).
        first: the first pass of stage 1 (for kappa), or None (``fits``).
    """
    first = fits if first is None else first
    out = [{} for _ in fits]
    for pat in PATTERNS:
        idx = [i for i, f in enumerate(fits) if f.spec.point.pattern == pat]
        U = np.array([normalise(fits[i].spec.point) for i in idx])
        for q, poly in schedule.quantities[pat].items():
            X = LogPolynomial.basis(poly.terms, U)
            y = np.log([(first if q == "turn_drag" else fits)[i].values[q] for i in idx])
            pred = y - _loo_residuals(X, y)[1]
            for j, i in enumerate(idx):
                out[i][q] = float(np.exp(pred[j]))
    return out


def training_leave_one_out(fits: list[GaitFit], schedule: Schedule, refs: list[Reference], *,
                           first: list[GaitFit] | None = None, model=None) -> dict:
    """Each training run against the control-oriented model under the values that
    stage 2 gives it without its own (:func:`leave_one_out_values`): ``{"rows":
    [...], "summary": {...}}`` as :func:`validate`'s, a cross-validation of the
    whole fit that does not touch the held-out gaits. (The others' values are those
    of the full fit: their second pass held kappa at a schedule that saw the gait.)

    Args:
        fits: the per-gait values of stage 1 (in the order of ``refs``).
        schedule: the fitted schedule.
        refs: the training reference runs.
        first: the first pass of stage 1 (for kappa), or None.
        model: the control-oriented model, or None.
    """
    model = model or make_model("control-oriented", ControlOrientedParams.paper(10))
    rows = []
    for ref, v in zip(refs, leave_one_out_values(fits, schedule, first)):
        q = {pat: {name: LogPolynomial.constant(val) for name, val in v.items()}
             for pat in PATTERNS}
        rows.append({"name": ref.spec.name, "pattern": ref.spec.point.pattern,
                     **evaluate(dataclasses.replace(schedule, quantities=q), ref, model=model)})
    return {"rows": rows, "summary": _summary(rows)}


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def calibrate_schedule(train: list[RunSpec] | None = None, heldout: list[RunSpec] | None = None,
                       *, n_links: int = 10, base: ControlOrientedParams | None = None,
                       reference: str = "complex", reference_schedule: Schedule | None = None,
                       free: tuple = STAGE1_FREE,
                       progress: Callable[[str], None] | None = _stderr) -> tuple[Schedule, dict]:
    """The whole calibration: reference runs of the training design, stage 1, stage 2,
    validation on the held-out design against the constant fit and the paper's
    coefficients. Returns the schedule (its metadata hold the design and the
    validation) and the report.

    Args:
        train, heldout: the designs (default :func:`training_design`,
            :func:`heldout_design`).
        n_links: N.
        base: the held coefficients (default the paper's).
        reference: ``"complex"``, or ``"synthetic"``: the control-oriented model
            under ``reference_schedule`` (with its power factor) stands for the
            complex model (recovery tests).
        reference_schedule: the known schedule of a synthetic reference.
        free: what stage 1 fits per gait (:data:`STAGE1_FREE`: the map, the two
            turning values and the turn drag kappa).
        progress: called with a line of text per step (default: stderr).
    """
    say = progress or (lambda m: None)
    t_start = time.perf_counter()
    train = training_design() if train is None else list(train)
    heldout = heldout_design() if heldout is None else list(heldout)
    base = base or ControlOrientedParams.paper(n_links)
    co_model = make_model("control-oriented", base)
    def complex_ref(spec):
        return reference_run(spec, n_links, cx_model)

    def synthetic_ref(spec):
        sc = reference_schedule.coefficients(spec.point, warn=False)
        r = run_gait(co_model, spec, sc.params, sc.amplitude_map, sc.turn_drag)
        return Reference(spec, r.t, r.heading, r.forward_velocity, r.joints,
                         sc.power_factor * r.power)

    makers = {"complex": complex_ref, "synthetic": synthetic_ref}
    if reference not in makers:
        raise ValueError(f"reference must be one of {sorted(makers)}, got {reference!r}")
    make_ref = makers[reference]
    if make_ref is synthetic_ref and reference_schedule is None:
        raise ValueError("a synthetic reference needs reference_schedule")
    if make_ref is complex_ref:
        cx_model = make_model("complex", paper_params("complex", n_links))
    refs_train = []
    for i, spec in enumerate(train):
        refs_train.append(make_ref(spec))
        say(f"training reference {i + 1}/{len(train)} {spec.name} "
            f"[{time.perf_counter() - t_start:.0f} s]")
    schedule, cv, fits, first = _stage1(refs_train, base, co_model, free, lambda m: say(
        f"{m} [{time.perf_counter() - t_start:.0f} s]"))
    const = constant_schedule(fits, base)
    paper = Schedule.constant(base)
    refs = []
    for i, spec in enumerate(heldout):
        refs.append(make_ref(spec))
        say(f"held-out reference {i + 1}/{len(heldout)} {spec.name} "
            f"[{time.perf_counter() - t_start:.0f} s]")
    report = validate({"scheduled": schedule, "constant": const, "paper": paper}, refs,
                      model=co_model, progress=say)
    report["stage1"] = [{**f.spec.to_dict(), **f.values, "speed_error": f.speed_error,
                         "heading_error_deg": math.degrees(f.heading_error)} for f in fits]
    report["degrees"] = {pat: {q: p.degree for q, p in schedule.quantities[pat].items()}
                         for pat in PATTERNS}
    report["at_bounds"] = schedule.at_bounds()
    report["training_leave_one_out"] = training_leave_one_out(fits, schedule, refs_train,
                                                              first=first, model=co_model)
    say("training gaits, stage 2 left one out: {within_acceptance}/{n} within; max heading "
        "{max_heading_error_deg:.2f} deg".format(n=len(fits),
                                                 **report["training_leave_one_out"]["summary"]))
    report["wall_time_s"] = time.perf_counter() - t_start
    meta = _metadata(reference, train, heldout, report, schedule)
    return dataclasses.replace(schedule, metadata=meta), report


def _stage1(refs, base, model, free, say):
    """Stage 1 on every training run, then stage 2; with the turn drag among ``free``,
    kappa is scheduled first and the other values are fitted again with kappa held
    at its schedule (per gait it trades against the turning gain and scatters; held
    smooth, the rest follows it). Returns ``(schedule, cv, fits, first)``, ``first``
    the first pass (``fits`` itself without the turn drag)."""
    fits = []
    for i, ref in enumerate(refs):
        fits.append(fit_gait(ref, base, model=model, free=free))
        say(f"train {i + 1}/{len(refs)} {_describe(fits[-1])}")
    schedule, cv = fit_schedule(fits, base)
    if "turn_drag" not in free:
        return schedule, cv, fits, fits
    held = {pat: {"turn_drag": (schedule.quantities[pat]["turn_drag"], cv[pat]["turn_drag"])}
            for pat in PATTERNS}
    rest = tuple(q for q in free if q != "turn_drag")
    first = fits
    fits = [fit_gait(ref, base, model=model, free=rest,
                     turn_drag=schedule.values(ref.spec.point)["turn_drag"]) for ref in refs]
    say("stage 1 again with the turn drag held at its schedule")
    return (*fit_schedule(fits, base, held=held), fits, first)


def _describe(gf: GaitFit) -> str:
    v = gf.values
    return (f"{gf.spec.name} ({gf.runs} runs): k = {v['amplitude_map']:.4f} m/rad, c_t = "
            f"{v['c_t']:.4g}, c_n - c_t = {v['c_n_excess']:.4g}, mu_n = {v['mu_n']:.4g}, "
            f"lambda_1/(1+lambda_3) = {v['lambda_1_ratio']:.4g}, lambda_2/lambda_1 = "
            f"{v['turning_gain']:.4g}, turn drag {v.get('turn_drag', 0):.4g}, power factor "
            f"{v['power_factor']:.4f}; speed "
            f"{100 * gf.speed_error:+.3f} %, heading {math.degrees(gf.heading_error):.2f} deg")


def _metadata(reference, train, heldout, report, schedule) -> dict:
    return {"method": "two-stage (per-gait fits, then log-polynomial regression, degree "
                      "by leave-one-out cross-validation)",
            "reference": reference,
            "design": {"train": [s.to_dict() for s in train],
                       "heldout": [s.to_dict() for s in heldout]},
            "validation": {"summary": report["summary"], "heldout": report["heldout"],
                           "training_leave_one_out": report["training_leave_one_out"]["summary"]},
            "degrees": report["degrees"],
            "cross_validation_loo_rms_log": schedule.metadata["cross_validation_loo_rms_log"],
            "versions": _versions()}


def _versions() -> dict:
    import casadi
    import scipy

    try:
        from importlib.metadata import version
        own = version("snakeocp")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        own = "unknown"
    return {"snakeocp": own, "casadi": casadi.__version__, "numpy": np.__version__,
            "scipy": scipy.__version__}


def axis_sweep(schedule: Schedule, pattern: str, axis: str, n: int = 7, *,
               duration: float = 60.0, turn: tuple = (25.0, 42.0, 0.2),
               n_links: int = 10) -> list[dict]:
    """Both models along one gait parameter through the envelope's centre: mean
    speed [m/s] and turning rate [deg/s] (change of the period-mean heading over
    the turn, per second) of the complex model and of the scheduled
    control-oriented model.

    Args:
        schedule: the schedule.
        pattern: ``"lateral"`` or ``"eel"``.
        axis: ``"alpha"``, ``"omega"`` or ``"beta"``.
        n: points from the low to the high end of the envelope.
        duration: each run's length [s].
        turn: ``(t0, t1, fraction)`` of the one turn.
        n_links: N.
    """
    env = schedule.envelope[pattern]
    centre = {p: 0.5 * (lo + hi) for p, (lo, hi) in env.items()}
    cx = make_model("complex", paper_params("complex", n_links))
    co = make_model("control-oriented", ControlOrientedParams.paper(n_links))
    rows = []
    for x in np.linspace(*env[axis], n):
        deg = {**centre, axis: float(x)}
        point = GaitPoint.from_degrees(pattern, deg["alpha"], deg["omega"], deg["beta"])
        spec = RunSpec(point, duration, (tuple(turn),), f"{pattern}-{axis}-{x:g}")
        ref = reference_run(spec, n_links, cx)
        sc = schedule.coefficients(point, warn=False)
        run = run_gait(co, spec, sc.params, sc.amplitude_map, sc.turn_drag)
        a, b, _ = spec.offsets()[0]

        def rate(r):
            tc, m = period_mean(r.t, r.heading, spec.period)
            return math.degrees(np.interp(b, tc, m) - np.interp(a, tc, m)) / (b - a)

        rows.append({"axis": axis, "value": float(x), **deg, "complex_speed_m_s": ref.mean_speed,
                     "scheduled_speed_m_s": run.mean_speed, "complex_turn_deg_s": rate(ref),
                     "scheduled_turn_deg_s": rate(run)})
    return rows
