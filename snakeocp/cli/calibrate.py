"""``snakeocp calibrate``: fit the control-oriented coefficients to complex-model runs."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

from ._common import (IterationLog, Progress, add_json_flag, declared_model, emit_json, given,
                      info, record_resolved, warn, warn_all)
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


#: the constant fit's options and their defaults (None on the parser, so that a
#: gait-schedule run leaves them unset in its settings file; resolved by
#: :func:`resolve_fit`); the flags among them select nothing while they are off
CONSTANT_DEFAULTS = {"gait_set": "default", "samples_per_period": 16, "data": None,
                     "free": None, "fix": [], "amplitude_map": "shared",
                     "amplitude_map_start": None, "amplitude_power": False,
                     "start_factor": 1.0, "filter": "heading", "substeps": 2,
                     "max_iter": 200, "hessian": "exact", "bound_factor": 30.0,
                     "no_identifiability": False, "verbose": False}
#: the most gaits per pattern of a schedule's design (1024: hours of runs and fits)
MAX_DESIGN = 1024
#: the constant-fit options that choose its data, and so the constant fit itself
SELECTS_CONSTANT = ("gait_set", "data")
#: the gait schedule's options and their defaults (None on the parser)
SCHEDULE_DEFAULTS = {"train_sobol": 32, "train_seed": 0, "heldout_seed": 12,
                     "heldout_interior": 2}


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "calibrate", help="fit the control-oriented coefficients to complex-model runs",
        description="Fit the control-oriented model to complex-model runs. By default a gait "
                    "schedule: c_t, c_n, mu_n, lambda_1..3, the amplitude map (complex-model "
                    "joint angle to control-oriented joint displacement) and a power factor "
                    "as smooth functions of the gait over the envelope, validated on held-out "
                    "gaits (the recommended calibration; --out fitted.toml writes the file "
                    "that --params reads). --constant fits one set of constants instead, by "
                    "multiple shooting with IPOPT (for comparison).")
    p.add_argument("--links", type=int,
                   help="number of links N (default 10; with an existing --data file, its N)")
    p.add_argument("--out", metavar="FILE", help="write the fitted schedule or coefficients "
                   "(.toml or .json)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--schedule", action="store_true",
                      help="fit the gait schedule (the default; kept for older command lines)")
    kind.add_argument("--constant", action="store_true",
                      help="fit one set of constant coefficients instead of the gait schedule "
                           "(--gait-set or --data select it too)")
    _schedule_arguments(p)
    _constant_arguments(p)
    add_json_flag(p)
    p.set_defaults(func=run)


def _schedule_arguments(p) -> None:
    """The gait schedule's options (defaults in :data:`SCHEDULE_DEFAULTS`)."""
    g = p.add_argument_group(
        "gait schedule (the default)", "fits coefficients, the amplitude map and a power factor "
        "that depend on the gait (pattern, alpha, omega, beta) over the envelope (lateral alpha "
        "8-30 deg, eel 8-40 deg, omega 60-180 deg/s, beta 20-60 deg, N = 10, kp = 200, kd = "
        "50), in two stages (per-gait fits, then a log-polynomial regression), and validates "
        "it on an independent held-out design; --out writes the schedule, envelope, design "
        "and validation")
    g.add_argument("--train-sobol", type=int,
                   help="scrambled Sobol training gaits per pattern (a power of 2; the 8 "
                        "corners of the envelope are added; default 32)")
    g.add_argument("--train-seed", type=int, help="seed of the training design (default 0)")
    g.add_argument("--heldout-seed", type=int,
                   help="seed of the held-out design (default 12)")
    g.add_argument("--heldout-interior", type=int,
                   help="Latin-hypercube held-out gaits per pattern besides the 6 edge "
                        "midpoints (default 2)")


def _constant_arguments(p) -> None:
    """The constant fit's options (defaults in :data:`CONSTANT_DEFAULTS`)."""
    from ..calibration import AMPLITUDE_MAP_MODES, DEFAULT_FREE, FILTERS, GAIT_SETS

    c = p.add_argument_group(
        "constant fit (--constant)", "fits c_t, c_n, mu_n, lambda_1..3 and the amplitude map as "
        "constants by multiple shooting with IPOPT; --gait-set and --data select this fit, "
        "the other options here need one of them or --constant")
    c.add_argument("--gait-set", choices=sorted(GAIT_SETS),
                   help="the gaits to generate (default 'default'; ignored with an existing "
                        "--data file)")
    c.add_argument("--samples-per-period", type=int,
                   help="samples per gait period of the data grid (default 16)")
    c.add_argument("--data", metavar="FILE.nc",
                   help="calibration data: read it if it exists, else generate and save it")
    c.add_argument("--free",
                   help="comma-separated coefficients to fit (default "
                        f"{','.join(DEFAULT_FREE)}, all but lambda_3: eq. (40f) fixes only "
                        "lambda_1/(1+lambda_3) and lambda_2/(1+lambda_3))")
    c.add_argument("--fix", action="append", type=_fixed, default=[], metavar="NAME=VALUE",
                   help="fix a coefficient to VALUE (> 0); repeatable")
    c.add_argument("--amplitude-map", choices=AMPLITUDE_MAP_MODES,
                   help="fit one map for all gaits (default 'shared'), one per pattern, or "
                        "keep it fixed")
    c.add_argument("--amplitude-map-start", type=float,
                   help="start (or fixed) amplitude map [m/rad] (default 0.043 m / 13.9 deg)")
    c.add_argument("--amplitude-power", action="store_true",
                   help="also fit an exponent gamma: "
                        "amplitude = k alpha_ref (alpha/alpha_ref)^gamma, "
                        "alpha_ref = 13.9 deg (default: linear map, gamma = 1)")
    c.add_argument("--start-factor", type=float,
                   help="start every free coefficient at this multiple of the paper's value "
                        "(default 1)")
    c.add_argument("--filter", choices=FILTERS,
                   help="compare period-mean orientation (default 'heading'), period means "
                        "of every channel, or everything as it is")
    c.add_argument("--substeps", type=int, help="RK4 steps per sample (default 2)")
    c.add_argument("--max-iter", type=int, help="IPOPT iteration limit (default 200)")
    c.add_argument("--hessian", choices=["exact", "gauss-newton"],
                   help="IPOPT's Hessian (default 'exact')")
    c.add_argument("--bound-factor", type=float, help="keep each fitted value within this "
                   "factor of the paper's, in (1, 100] (default 30)")
    c.add_argument("--no-identifiability", action="store_true",
                   help="skip the sensitivity analysis")
    c.add_argument("--verbose", action="store_true", help="show IPOPT's log (stderr is kept "
                   "clean of it with --json)")


def _option_set(args, dest: str) -> bool:
    """Whether option ``dest`` holds a value (a flag: on; a list: not empty)."""
    v = getattr(args, dest, None)
    return not (v is None or v is False or (isinstance(v, list) and not v))


def resolve_fit(args) -> str:
    """``"constant"`` or ``"schedule"``: the fit the options ask for, with the other
    fit's options refused (ValueError naming them) and the chosen fit's defaults
    filled in and recorded for the settings file.

    ``--constant``, ``--gait-set`` or ``--data`` select the constant fit; its other
    options need one of them; the schedule's options and ``--schedule`` refuse the
    constant fit's.

    Args:
        args: the parsed command line (updated in place).
    """
    constant_opts = [d for d in CONSTANT_DEFAULTS if _option_set(args, d)]
    schedule_opts = [d for d in SCHEDULE_DEFAULTS if _option_set(args, d)]
    flag = lambda d: "--" + d.replace("_", "-")                      # noqa: E731
    if args.schedule and args.constant:
        raise ValueError("--schedule and --constant exclude each other")
    selectors = [d for d in constant_opts if d in SELECTS_CONSTANT]
    if args.schedule and constant_opts:
        raise ValueError(f"{flag(constant_opts[0])} is an option of the constant fit "
                         "(--constant), not of the gait schedule (--schedule)")
    constant = bool(args.constant or selectors)
    if constant and schedule_opts:
        why = "--constant" if args.constant else flag(selectors[0])
        raise ValueError(f"{flag(schedule_opts[0])} is an option of the gait schedule, but "
                         f"{why} selects the constant fit")
    if not constant and constant_opts:
        raise ValueError(f"{flag(constant_opts[0])} is an option of the constant fit: add "
                         "--constant (or --gait-set / --data); the default is the gait "
                         "schedule, which has no such option")
    from ..calibration import DEFAULT_FREE

    defaults = dict(CONSTANT_DEFAULTS, free=",".join(DEFAULT_FREE)) if constant \
        else SCHEDULE_DEFAULTS
    unset = {d: v for d, v in defaults.items() if getattr(args, d, None) is None}
    for d, v in unset.items():
        setattr(args, d, v)
    record_resolved(args, **unset)
    if constant and not args.constant:
        info(f"calibrate: {flag(selectors[0])} selects the constant fit (--constant)")
    if args.links is None:       # the constant fit's data file may set it (_check_data)
        args.links = 10
        record_resolved(args, links=10)
    return "constant" if constant else "schedule"


def run(args) -> int:
    """The gait schedule (:func:`run_schedule`) or the constant fit: generate or read
    the data, fit, report; 0 when the fit converged, else 1.

    Args:
        args: the parsed command line.
    """
    if resolve_fit(args) == "schedule":
        return run_schedule(args)
    from ..calibration import MAX_BOUND_FACTOR, check_coefficients, fit
    from ..calibration.report import calibration_report
    from ..coefficients import save_coefficient_file
    from ..params import ControlOrientedParams
    from ..progress import iteration_progress
    from ..status import watch_interrupts

    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    check_coefficients(free, dict(args.fix))           # before minutes of data generation
    if not (math.isfinite(args.start_factor) and args.start_factor > 0):
        raise ValueError(f"--start-factor must be > 0, got {args.start_factor}")
    if not 1 < args.bound_factor <= MAX_BOUND_FACTOR:             # NaN fails too
        raise ValueError(f"--bound-factor must be in (1, {MAX_BOUND_FACTOR:g}] (a factor "
                         f"from the paper's values), got {args.bound_factor:g}")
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


def _check_data(args, data) -> None:
    """Data read from ``--data`` set N, the sampling and the gait set: ``--links``,
    ``--samples-per-period`` or ``--gait-set`` given otherwise are refused, not
    ignored; left out, they take the data's values, recorded for the settings
    file (data of no named gait set leave ``--gait-set`` as it is).

    Args:
        args: the parsed arguments (updated in place).
        data: the :class:`~snakeocp.calibration.CalibrationData` read.
    """
    from ..calibration import GAIT_SETS, gait_set

    names = [r.spec.name for r in data.runs]
    sets = [k for k in sorted(GAIT_SETS) if [g.name for g in gait_set(k)] == names]
    held = {"links": data.n_links, "samples_per_period": data.samples_per_period,
            "gait_set": sets[0] if sets else None}
    for dest, have in held.items():
        if have is None:
            continue
        flag = "--" + dest.replace("_", "-")
        if given(args, dest) and getattr(args, dest) != have:
            raise ValueError(f"{flag} {getattr(args, dest)}: the data in {args.data} have "
                             f"{flag[2:]} {have}; give {flag} {have}, or another --data to "
                             "generate new data")
        setattr(args, dest, have)
        record_resolved(args, **{dest: have})


def _data(args):
    """The reference runs: read from ``--data`` if that file exists, else generated
    (and written to ``--data`` when given)."""
    from ..calibration import CalibrationData, gait_set, generate_data

    if args.data and Path(args.data).exists():
        data = CalibrationData.from_netcdf(args.data)
        info(f"read {len(data.runs)} runs from {args.data}")
        _check_data(args, data)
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
    """``snakeocp calibrate`` (the gait schedule): fit, validate, write the schedule file.

    Args:
        args: the parsed command line.
    """
    from ..calibration.schedule_fit import calibrate_schedule, heldout_design, training_design

    if args.links != 10:
        warn(f"N = {args.links} lies outside the calibration envelope (N = 10)")
    # each gait is a 120 s complex-model run and a per-gait fit (seconds to a minute)
    for dest, low, high in (("train_sobol", 1, MAX_DESIGN), ("heldout_interior", 0, MAX_DESIGN),
                            ("train_seed", 0, None), ("heldout_seed", 0, None)):
        v = getattr(args, dest)
        if v < low or (high is not None and v > high):
            raise ValueError(f"--{dest.replace('_', '-')} must be an integer in [{low}, "
                             f"{high if high is not None else 'inf'}], got {v}")
    if args.train_sobol & (args.train_sobol - 1):
        raise ValueError(f"--train-sobol must be a power of 2, got {args.train_sobol}")
    train = training_design(args.train_sobol, seed=args.train_seed)
    heldout = heldout_design(args.heldout_seed, n_interior=args.heldout_interior)
    info(f"gait schedule: {len(train)} training gaits, {len(heldout)} held-out gaits")
    schedule, report = calibrate_schedule(train, heldout, n_links=args.links, progress=info)
    out = {"summary": report["summary"], "heldout": report["heldout"],
           "degrees": report["degrees"], "at_bounds": report["at_bounds"],
           "stage1": report["stage1"], "wall_time_s": report["wall_time_s"],
           "training_leave_one_out": report["training_leave_one_out"]}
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
