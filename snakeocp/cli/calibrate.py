"""``snakeocp calibrate``: fit the control-oriented coefficients to complex-model runs."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

from ._common import (IterationLog, Progress, add_json_flag, declared_model, emit_json, info,
                      record_resolved, warn, warn_all)
from ._interrupt import save_on_hard_stop
from ._output import Output, atomic_write, partial_path


def _fixed(text: str):
    try:
        name, value = text.split("=")
        return name.strip(), float(value)
    except ValueError:
        raise ValueError(f"--fix must be NAME=VALUE, got {text!r}") from None

#: the files this command writes (checked before the run, see snakeocp.cli._output);
#: --data is read when it exists, else generated and written
OUTPUTS = {"out": Output((".toml", ".json")),
           "data": Output((".nc",), kind="input-or-output")}


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    from ..calibration import AMPLITUDE_MAP_MODES, DEFAULT_FREE, FILTERS, GAIT_SETS

    p = sub.add_parser(
        "calibrate", help="fit the control-oriented coefficients to complex-model runs",
        description="Fit c_t, c_n, mu_n, lambda_1..3 (and the amplitude map from the complex "
                    "model's joint angles to the control-oriented joint displacements) by "
                    "multiple shooting with IPOPT.")
    p.add_argument("--gait-set", choices=sorted(GAIT_SETS), default="default",
                   help="the gaits to generate (ignored with an existing --data file)")
    p.add_argument("--links", type=int, default=10, help="number of links N (default 10)")
    p.add_argument("--samples-per-period", type=int, default=16,
                   help="samples per gait period of the data grid (default 16)")
    p.add_argument("--data", metavar="FILE.nc",
                   help="calibration data: read it if it exists, else generate and save it")
    p.add_argument("--free", default=",".join(DEFAULT_FREE),
                   help="comma-separated coefficients to fit (default all but lambda_3: "
                        "eq. (40f) fixes only lambda_1/(1+lambda_3) and lambda_2/(1+lambda_3))")
    p.add_argument("--fix", action="append", type=_fixed, default=[], metavar="NAME=VALUE",
                   help="fix a coefficient to VALUE (> 0); repeatable")
    p.add_argument("--amplitude-map", choices=AMPLITUDE_MAP_MODES, default="shared",
                   help="fit one map for all gaits (default), one per pattern, or keep it fixed")
    p.add_argument("--amplitude-map-start", type=float,
                   help="start (or fixed) amplitude map [m/rad] (default 0.043 m / 13.9 deg)")
    p.add_argument("--amplitude-power", action="store_true",
                   help="also fit an exponent gamma: "
                        "amplitude = k alpha_ref (alpha/alpha_ref)^gamma, "
                        "alpha_ref = 13.9 deg (default: linear map, gamma = 1)")
    p.add_argument("--start-factor", type=float, default=1.0,
                   help="start every free coefficient at this multiple of the paper's value")
    p.add_argument("--filter", choices=FILTERS, default="heading",
                   help="compare period-mean orientation (default), period means of every "
                        "channel, or everything as it is")
    p.add_argument("--substeps", type=int, default=2, help="RK4 steps per sample (default 2)")
    p.add_argument("--max-iter", type=int, default=200, help="IPOPT iteration limit")
    p.add_argument("--hessian", choices=["exact", "gauss-newton"], default="exact")
    p.add_argument("--bound-factor", type=float, default=30.0,
                   help="keep each fitted value within this factor of the paper's (default 30)")
    p.add_argument("--out", metavar="FILE", help="write the fitted coefficients (.toml or .json)")
    p.add_argument("--no-identifiability", action="store_true",
                   help="skip the sensitivity analysis")
    p.add_argument("--verbose", action="store_true", help="show IPOPT's log (stderr is kept "
                   "clean of it with --json)")
    g = p.add_argument_group(
        "gait schedule", "--schedule fits coefficients and the amplitude map that depend on the "
        "gait (pattern, alpha, omega, beta) over the envelope (lateral alpha 8-30 deg, eel 8-40 "
        "deg, omega 60-180 deg/s, beta 20-60 deg, N = 10, kp = 200, kd = 50), in two stages "
        "(per-gait fits, then a log-polynomial regression), and validates it on an independent "
        "held-out design; --out writes the schedule, envelope, design and validation")
    g.add_argument("--schedule", action="store_true",
                   help="fit a gait schedule instead of one set of constants")
    g.add_argument("--train-sobol", type=int, default=32,
                   help="scrambled Sobol training gaits per pattern (a power of 2; the 8 "
                        "corners of the envelope are added; default 32)")
    g.add_argument("--train-seed", type=int, default=0, help="seed of the training design")
    g.add_argument("--heldout-seed", type=int, default=12, help="seed of the held-out design")
    g.add_argument("--heldout-interior", type=int, default=2,
                   help="Latin-hypercube held-out gaits per pattern besides the 6 edge "
                        "midpoints (default 2)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Generate or read the data, fit, report; 0 when the fit converged, else 1.

    Args:
        args: the parsed command line.
    """
    if args.schedule:
        return run_schedule(args)
    from ..calibration import check_coefficients, fit
    from ..calibration.report import calibration_report
    from ..coefficients import save_coefficient_file
    from ..params import ControlOrientedParams
    from ..progress import iteration_progress
    from ..status import watch_interrupts

    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    check_coefficients(free, dict(args.fix))           # before minutes of data generation
    if not (math.isfinite(args.start_factor) and args.start_factor > 0):
        raise ValueError(f"--start-factor must be > 0, got {args.start_factor}")
    if args.out and Path(args.out).suffix.lower() not in (".toml", ".json"):
        raise ValueError(f"--out must end in .toml or .json, got {args.out}")
    data = _data(args)
    paper = ControlOrientedParams.paper(data.n_links).coefficients()
    start = {k: v * (args.start_factor if k in free else 1.0) for k, v in paper.items()}
    kstart = args.amplitude_map_start
    if kstart is None and (args.start_factor == 1.0 or args.amplitude_map == "fixed"):
        from ..calibration.parameterisation import PAPER_AMPLITUDE_MAP
        record_resolved(args, amplitude_map_start=PAPER_AMPLITUDE_MAP)   # the fit's default
    if kstart is not None and args.start_factor != 1.0 and args.amplitude_map != "fixed":
        kstart = kstart * args.start_factor
    info(f"fitting {', '.join(free) or 'no coefficients'} "
         f"(amplitude map: {args.amplitude_map}) to {len(data.train)} training gaits")
    with watch_interrupts() as interrupt, iteration_progress(IterationLog("calibrate")), \
            _data_kept_on_interrupt(args), save_on_hard_stop(lambda res: _hard_stop(args, res)):
        result = fit(data, free=free, start=start, fixed=dict(args.fix) or None,
                     amplitude_map=args.amplitude_map, amplitude_map_start=kstart,
                     amplitude_power=args.amplitude_power,
                     filter=args.filter, substeps=args.substeps, max_iter=args.max_iter,
                     hessian=args.hessian, bound_factor=args.bound_factor,
                     verbose=args.verbose and not args.json, raise_on_failure=False)
    if interrupt.fired:
        return _interrupted(args, result)
    info(f"{result.message} ({result.wall_time:.1f} s)")
    if result.at_bound:
        warn(f"{', '.join(result.at_bound)} ended on the bound "
             f"(a factor {args.bound_factor:g} from the paper's value)")
    _check_validity(result, data)
    report = calibration_report(result, data, with_identifiability=not args.no_identifiability,
                                progress=info)
    coeffs = result.coefficient_table()
    out = {"coefficients": coeffs, **{k: v for k, v in report.items() if k != "coefficients"}}
    out["solver_status"] = result.ipopt_status
    out["status"] = result.status.value
    out["message"] = result.message
    out["success"] = result.success
    if args.out:          # a fit that did not converge goes beside the asked name
        path = Path(args.out if result.success else partial_path(args.out))
        extra = {} if result.success else {"status": result.status.value,
                                           "message": result.message}
        with atomic_write(path) as tmp:
            save_coefficient_file(tmp, "control-oriented", coeffs, **extra)
        out["coefficient_file" if result.success else "partial_file"] = str(path)
        info(f"wrote {path}" + ("" if result.success else " (not converged: the best "
                                                           "iterate, not an optimum)"))
    if args.json:
        emit_json(out)
    else:
        for k, v in coeffs.items():
            info(f"  {k:>22s} = {v:.6g}")
        for split in ("train", "held_out"):
            for label in ("paper", "fitted"):
                s = report[split][label]["summary"]
                if s:
                    info(f"  {split:>8s} {label:>6s}: max |velocity error| "
                         f"{s['max_abs_velocity_error_percent']:.2f} %, max orientation RMS "
                         f"{s['max_orientation_rms_deg']:.2f} deg")
    return 0 if result.success else 1


@contextlib.contextmanager
def _data_kept_on_interrupt(args):
    """Say, when Ctrl-C stops the fit before IPOPT runs, where the data were kept."""
    try:
        yield
    except KeyboardInterrupt:
        if args.data:
            info(f"calibrate: interrupted before the fit ran; the data are kept in {args.data}")
        raise


def _write_interrupted(args, result, how: str = "interrupted by the user") -> Path:
    """The kept iterate of an interrupted fit in ``NAME.partial.toml`` (status inside)."""
    from ..coefficients import save_coefficient_file

    path = partial_path(args.out)
    with atomic_write(path) as tmp:
        save_coefficient_file(tmp, "control-oriented", result.coefficient_table(),
                              status="interrupted", message=f"{how}; {result.message}")
    return path


def _hard_stop(args, result) -> None:
    """Ctrl-C that IPOPT did not let stop in time: the iterate kept so far, if ``--out``."""
    if args.out:
        path = _write_interrupted(args, result, "interrupted by the user (saved by the "
                                                "hard stop, inside an IPOPT iteration)")
        info(f"calibrate: kept the best iterate in {path}")


def _interrupted(args, result) -> int:
    """Ctrl-C during the fit: the best iterate IPOPT visited beside the asked name
    (``NAME.partial.toml``, its status inside), the data file kept; exit 130."""
    kept = [f"the data in {args.data}"] if args.data else []
    coeffs = result.coefficient_table()
    if args.out:
        path = _write_interrupted(args, result)
        kept.append(f"the best iterate in {path}")
    info(f"calibrate: interrupted; kept {' and '.join(kept) or 'nothing (no --out, --data)'}")
    if args.json:
        emit_json({"status": "interrupted", "message": result.message,
                   "coefficients": coeffs, "partial_file": str(path) if args.out else None,
                   "data_file": args.data})
    return 130


def _data(args):
    """The reference runs: read from ``--data`` if that file exists, else generated
    (and written to ``--data`` when given)."""
    from ..calibration import CalibrationData, gait_set, generate_data

    if args.data and Path(args.data).exists():
        data = CalibrationData.from_netcdf(args.data)
        info(f"read {len(data.runs)} runs from {args.data}")
        return data
    from ..status import SolveInterrupted

    prog = Progress("simulate complex model", enabled=True)
    try:
        data = generate_data(gait_set(args.gait_set), n_links=args.links,
                             samples_per_period=args.samples_per_period,
                             progress=lambda i, n, name: prog(i, n))
    except SolveInterrupted as stop:     # Ctrl-C: the finished runs beside --data
        path = partial_path(args.data) if args.data and stop.result is not None else None
        if path is not None:
            with atomic_write(path) as tmp:
                stop.result.to_netcdf(tmp)
        message = f"{stop}; " + (f"they are kept in {path}" if path else "none kept (no --data)")
        if args.json:
            emit_json({"status": "interrupted", "message": message,
                       "partial_data_file": str(path) if path else None})
        raise SolveInterrupted(message, stop.result) from None
    if args.data:
        with atomic_write(args.data) as tmp:
            data.to_netcdf(tmp)
        info(f"wrote {args.data}")
    return data


def _check_validity(result, data) -> None:
    """Warn where the fitted control-oriented model runs its gaits outside its own
    range (:mod:`snakeocp.validity`): each gait of the data, mapped by the fitted
    amplitude map (offsets of the turns by the same multiplier), as a reference
    motion; one warning per quantity, the worst gait."""
    from .. import validity
    from ..calibration.parameterisation import joint_amplitude
    from ..params import ControlOrientedParams

    model = declared_model("control-oriented")
    params = ControlOrientedParams.paper(data.n_links).replace(**result.coefficients)
    found = []
    for run in data.runs:
        g = run.spec
        a = joint_amplitude(g.amplitude, g.pattern, result.amplitude_map,
                            result.amplitude_exponent)
        found.append(validity.check_motion(model, validity.gait_motion(g.gait(a), data.n_links),
                                           params, what=f"gait {g.name} (fitted map)"))
    warn_all(validity.worst_of(found, len(data.runs), "calibration gaits"))


def run_schedule(args) -> int:
    """``snakeocp calibrate --schedule``: fit, validate, write the schedule file.

    Args:
        args: the parsed command line.
    """
    from ..calibration.schedule_fit import calibrate_schedule, heldout_design, training_design

    if args.out and Path(args.out).suffix.lower() not in (".toml", ".json"):
        raise ValueError(f"--out must end in .toml or .json, got {args.out}")
    if args.links != 10:
        warn(f"N = {args.links} lies outside the calibration envelope (N = 10)")
    n = args.train_sobol
    if n < 1 or n & (n - 1):
        raise ValueError(f"--train-sobol must be a power of 2, got {n}")
    train = training_design(n, seed=args.train_seed)
    heldout = heldout_design(args.heldout_seed, n_interior=args.heldout_interior)
    info(f"gait schedule: {len(train)} training gaits, {len(heldout)} held-out gaits")
    schedule, report = calibrate_schedule(train, heldout, n_links=args.links, progress=info)
    out = {"summary": report["summary"], "heldout": report["heldout"],
           "degrees": report["degrees"], "at_bounds": report["at_bounds"],
           "stage1": report["stage1"], "wall_time_s": report["wall_time_s"]}
    if args.out:
        with atomic_write(args.out) as tmp:
            schedule.save(tmp)
        out["schedule_file"] = str(args.out)
        info(f"wrote {args.out}")
    for sentence in report["at_bounds"]:
        warn(sentence)
    if args.json:
        emit_json(out)
    else:
        for label, s in report["summary"].items():
            info(f"  {label:>9s}: max |speed error| {s['max_abs_speed_error_percent']:.2f} %, max "
                 f"heading error {s['max_heading_error_deg']:.2f} deg, max |power error| "
                 f"{s['max_abs_power_error_percent']:.2f} %; {s['within_acceptance']}/"
                 f"{len(report['heldout'])} within 3 % / 2 deg / 5 %")
    return 0
