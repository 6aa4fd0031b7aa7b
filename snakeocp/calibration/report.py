"""What a calibration found: values, costs, errors on held-out gaits, identifiability.

Errors of a coefficient set on a run (the control-oriented model simulated with
IDAS on the run's grid, joint amplitude and offset mapped by ``k``):

* ``mean_forward_velocity_error_percent``: ``100 (v_co - v_ref) / v_ref`` for the
  mean forward velocity over the run's velocity window (straight swimming);
* ``orientation_rms_deg``: RMS over the run of the difference of the
  *period-mean* orientations (trailing average over one gait period, from the
  end of the first period): the complex model's orientation is the mean link
  angle, which oscillates at the gait frequency, eq. (40f) has no such
  oscillation for lateral undulation; ``orientation_rms_raw_deg`` compares the
  orientations as they are;
* ``cm_path_rms``, ``cm_path_max``, ``cm_path_final`` [m]: distance between the
  two CM positions over the run, and ``cm_path_final_relative``, the final
  distance over the reference path length.
"""

from __future__ import annotations

import math

import numpy as np

from ..models import cached_model
from ..params import ControlOrientedParams
from ..simulate import simulate
from .data import CalibrationData, GaitRun
from .fit import CalibrationResult
from .parameterisation import ALPHA_REF, COEFFICIENTS, PAPER_AMPLITUDE_MAP, joint_amplitude
from .shooting import period_filter_matrix

__all__ = ["run_errors", "error_summary", "identifiability", "calibration_report", "evaluate",
           "trajectory_errors",
           "amplitude_map_from_file", "amplitude_scaling",
           "simulate_run", "CORRELATION_THRESHOLD"]

#: |correlation| above which a pair of fitted quantities is reported as strongly correlated
CORRELATION_THRESHOLD = 0.9


def simulate_run(run: GaitRun, coefficients: dict, amplitude_map, n_links: int,
                 exponent=None, rtol: float = 1e-8, atol: float = 1e-8):
    """The control-oriented model on ``run``'s gait and grid (IDAS).

    Args:
        run: the reference run (its gait, with the amplitude mapped, and its grid).
        coefficients: ``{name: value}`` replacing the paper's.
        amplitude_map: k [m/rad], a number or ``{pattern: k}``.
        n_links: N.
        exponent: gamma, a number or ``{pattern: gamma}`` (default 1).
        rtol, atol: IDAS tolerances.
    """
    params = ControlOrientedParams.paper(n_links).replace(**coefficients)
    model = cached_model("control-oriented", n_links)
    a = joint_amplitude(run.spec.amplitude, run.spec.pattern, amplitude_map, exponent)
    return simulate(model, run.spec.gait(a), run.spec.controller,
                    solver="idas", timepts=run.t, params=params, rtol=rtol, atol=atol)


def run_errors(run: GaitRun, traj, samples_per_period: int) -> dict:
    """Errors of the trajectory ``traj`` against the reference ``run`` (see module doc).

    Args:
        run: the reference run.
        traj: a :class:`~snakeocp.trajectory.Trajectory` on the run's grid.
        samples_per_period: samples per gait period of the grid.
    """
    spec = run.spec
    T = spec.period
    a, b = spec.velocity_window
    window = (a * T, b * T)            # traj is on the run's grid
    v_ref = traj.time_average(run.forward_velocity, window)
    v_co = traj.time_average(traj.forward_velocity, window)
    A = period_filter_matrix(run.t.size, samples_per_period)
    dh = traj.heading - run.heading
    d = np.linalg.norm(traj.cm_position - run.cm_position, axis=1)
    path_len = float(np.sum(np.linalg.norm(np.diff(run.cm_position, axis=0), axis=1)))
    return {
        "gait": spec.name, "pattern": spec.pattern, "role": spec.role,
        "mean_forward_velocity_reference": v_ref,
        "mean_forward_velocity_model": v_co,
        "mean_forward_velocity_error_percent": 100.0 * (v_co - v_ref) / v_ref,
        "orientation_rms_deg": math.degrees(float(np.sqrt(np.mean((A @ dh) ** 2)))),
        "orientation_rms_raw_deg": math.degrees(float(np.sqrt(np.mean(dh ** 2)))),
        "cm_path_rms": float(np.sqrt(np.mean(d ** 2))),
        "cm_path_max": float(d.max()),
        "cm_path_final": float(d[-1]),
        "cm_path_final_relative": float(d[-1] / path_len) if path_len > 0 else float("nan"),
        "status": traj.status,
    }


def error_summary(errors: list[dict]) -> dict:
    """Worst and mean errors over runs.

    Args:
        errors: :func:`run_errors` of each run.
    """
    if not errors:
        return {}
    v = np.array([abs(e["mean_forward_velocity_error_percent"]) for e in errors])
    o = np.array([e["orientation_rms_deg"] for e in errors])
    return {"max_abs_velocity_error_percent": float(v.max()),
            "mean_abs_velocity_error_percent": float(v.mean()),
            "max_orientation_rms_deg": float(o.max()),
            "mean_orientation_rms_deg": float(o.mean()),
            "max_cm_path_final_relative": float(max(e["cm_path_final_relative"]
                                                    for e in errors))}


def trajectory_errors(data: CalibrationData, runs, trajectories) -> dict:
    """Errors of ``trajectories`` (one per run, on its grid) against ``runs``:
    ``{"gaits": [run_errors ...], "summary": error_summary}``.

    Args:
        data: the calibration data (its grid).
        runs: the reference runs.
        trajectories: one trajectory per run, in the same order.
    """
    errs = [run_errors(run, traj, data.samples_per_period)
            for run, traj in zip(runs, trajectories, strict=True)]
    return {"gaits": errs, "summary": error_summary(errs)}


def evaluate(data: CalibrationData, runs, coefficients: dict, amplitude_map,
             exponent=None) -> dict:
    """The control-oriented model with the given coefficients on every run
    (:func:`simulate_run`) and its errors (:func:`trajectory_errors`).

    Args:
        data: the calibration data.
        runs: the runs to evaluate on.
        coefficients: ``{name: value}`` replacing the paper's.
        amplitude_map: k [m/rad], a number or ``{pattern: k}``.
        exponent: gamma, a number or ``{pattern: gamma}`` (default 1).
    """
    runs = list(runs)
    return trajectory_errors(data, runs, [simulate_run(run, coefficients, amplitude_map,
                                                       data.n_links, exponent)
                                          for run in runs])


def identifiability(result: CalibrationResult, threshold: float = CORRELATION_THRESHOLD) -> dict:
    """Singular values of the weighted sensitivity, confidence intervals, correlations.

    ``J = d r / d z`` is the sensitivity of the weighted residual to the free
    log-quantities ``z = log(value / paper value)`` along the model (node states
    follow ``z`` through the continuity constraints). The covariance
    ``s^2 (J^T J)^{-1}``, ``s^2 = |r|^2 / (n_r - n_z)``, treats the residual as
    white noise; model-structure error is neither white nor random, so the 95 %
    intervals are indicative only.

    Args:
        result: the fit (:class:`~.fit.CalibrationResult`).
        threshold: |correlation| from which a pair is reported.
    """
    prob = result.problem
    names = list(result.free)
    r, J = prob.sensitivity(result.z, result.nodes)
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    nr, nz = J.shape
    s2 = float(r @ r) / max(nr - nz, 1)
    rank_tol = sv[0] * 1e-8 if sv.size else 0.0
    rank = int(np.sum(sv > rank_tol))
    # covariance on the identifiable subspace (pseudo-inverse); a direction with a
    # zero singular value has no finite interval
    inv_sv2 = np.where(sv > rank_tol, 1.0 / np.where(sv > 0, sv, 1.0) ** 2, 0.0)
    cov = s2 * (Vt.T * inv_sv2) @ Vt
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    null_dirs = [{names[i]: float(Vt[j, i]) for i in range(nz)} for j in range(rank, nz)]
    in_null = np.zeros(nz, dtype=bool)
    for j in range(rank, nz):
        in_null |= np.abs(Vt[j]) > 1e-3
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(std, std)
    values = {**result.coefficients}
    for name in names:
        for stem, table in (("amplitude_map", result.amplitude_map),
                            ("amplitude_exponent", result.amplitude_exponent)):
            if name.startswith(stem):
                pat = name.removeprefix(stem + "_") if name != stem else None
                values[name] = table[pat] if pat else next(iter(table.values()))
    intervals = {}
    for i, name in enumerate(names):
        v = values[name]
        if in_null[i]:
            intervals[name] = {"value": v, "log_std": float("inf"), "ci95": [0.0, float("inf")],
                               "note": "not identifiable: it moves along a zero singular value"}
        else:
            intervals[name] = {"value": v, "log_std": float(std[i]),
                               "ci95": [v * math.exp(-1.96 * std[i]),
                                        v * math.exp(1.96 * std[i])]}
    pairs = []
    for i in range(nz):
        for j in range(i + 1, nz):
            if in_null[i] or in_null[j]:
                continue
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) >= threshold:
                pairs.append({"pair": [names[i], names[j]], "correlation": float(corr[i, j])})
    weakest = {names[i]: float(Vt[-1, i]) for i in range(nz)}
    return {"names": names, "singular_values": sv.tolist(),
            "condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"),
            "weakest_direction": weakest, "rank": rank,
            "unidentifiable_directions": null_dirs, "residual_variance": s2,
            "confidence_intervals": intervals,
            "correlation": np.where(np.isfinite(corr), corr, np.nan).tolist(),
            "strongly_correlated_pairs": pairs, "threshold": threshold}


def calibration_report(result: CalibrationResult, data: CalibrationData, *,
                       with_identifiability: bool = True, progress=None) -> dict:
    """Everything a reader needs to judge a fit, in SI units (``_deg`` in degrees).

    Args:
        result: the fit.
        data: the calibration data (held-out runs are those the fit did not use).
        with_identifiability: include :func:`identifiability`.
        progress: called with a line of text before each evaluation, or None.
    """
    paper = {k: getattr(ControlOrientedParams.paper(data.n_links), k) for k in COEFFICIENTS}
    train_runs = result.problem.runs
    names = {r.spec.name for r in train_runs}
    test_runs = [r for r in data.runs if r.spec.name not in names]
    out = {
        "coefficients": dict(result.coefficients),
        "amplitude_map": result.amplitude_map_value(),
        "amplitude_exponent": dict(result.amplitude_exponent),
        "alpha_ref": ALPHA_REF,
        "paper_coefficients": paper,
        "paper_amplitude_map": PAPER_AMPLITUDE_MAP,
        "free": list(result.free),
        "at_bound": result.at_bound,
        "solver": {"success": result.success, "status": result.status.value,
                   "message": result.message, "ipopt_status": result.ipopt_status,
                   "iterations": result.iterations, "kept": result.kept.value,
                   "wall_time": result.wall_time},
        "cost": {"fitted": result.cost, "start": result.start_cost,
                 "paper": result.problem.cost_at(paper, PAPER_AMPLITUDE_MAP)},
        "settings": result.settings,
    }
    sets = {"fitted": (result.coefficients, result.amplitude_map, result.amplitude_exponent),
            "paper": (paper, PAPER_AMPLITUDE_MAP, None)}
    for split, runs in (("train", train_runs), ("held_out", test_runs)):
        out[split] = {}
        for label, (c, k, g) in sets.items():
            if progress:
                progress(f"evaluating {label} coefficients on {split} gaits")
            out[split][label] = evaluate(data, runs, c, k, g)
    every = {label: out["train"][label]["gaits"] + out["held_out"][label]["gaits"]
             for label in sets}
    out["amplitude_scaling"] = {label: amplitude_scaling(e, data) for label, e in every.items()}
    if with_identifiability:
        out["identifiability"] = identifiability(result)
    return out


def amplitude_map_from_file(path) -> tuple[dict | float, dict | float | None]:
    """``(amplitude_map, amplitude_exponent)`` stored in a coefficient file written by
    ``snakeocp calibrate`` (the paper's pairing and gamma = 1 where absent).

    Args:
        path: the coefficient file (.toml or .json).
    """
    from ..coefficients import load_coefficient_file

    data = load_coefficient_file(path)
    table = data.get("coefficients", data)
    out = []
    for stem, default in (("amplitude_map", PAPER_AMPLITUDE_MAP), ("amplitude_exponent", 1.0)):
        per = {pat: float(table[f"{stem}_{pat}"]) for pat in ("lateral", "eel")
               if f"{stem}_{pat}" in table}
        if per:
            out.append({pat: per.get(pat, float(table.get(stem, default)))
                        for pat in ("lateral", "eel")})
        else:
            out.append(float(table.get(stem, default)))
    return out[0], out[1]


def amplitude_scaling(errors: list[dict], data: CalibrationData) -> list[dict]:
    """How the mean forward velocity grows with the amplitude: the log-log slope
    ``d log v / d log alpha`` for every (pattern, omega, beta) with two or more
    amplitudes among ``errors`` (as returned by :func:`evaluate`), for the reference
    model and the control-oriented model. The propulsion term of eq. (40g) is
    quadratic in the joint motion, so with a linear amplitude map the
    control-oriented slope is close to 2 whatever the coefficients.

    Args:
        errors: :func:`run_errors` of the runs.
        data: the calibration data (the runs' gait specs).
    """
    specs = {r.spec.name: r.spec for r in data.runs}
    groups: dict = {}
    for e in errors:
        s = specs[e["gait"]]
        groups.setdefault((s.pattern, round(s.frequency, 9), round(s.phase_shift, 9)),
                          []).append((s.amplitude, e["mean_forward_velocity_reference"],
                                      e["mean_forward_velocity_model"]))
    out = []
    for (pattern, omega, beta), pts in sorted(groups.items()):
        if len({a for a, _, _ in pts}) < 2:
            continue
        a, vr, vm = (np.array(z) for z in zip(*pts))
        if np.any(vr <= 0) or np.any(vm <= 0):
            continue
        la = np.log(a)
        out.append({"pattern": pattern, "frequency": omega, "phase_shift": beta,
                    "amplitudes_deg": np.degrees(a).tolist(),
                    "slope_reference": float(np.polyfit(la, np.log(vr), 1)[0]),
                    "slope_model": float(np.polyfit(la, np.log(vm), 1)[0])})
    return out
