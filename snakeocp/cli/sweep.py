"""``snakeocp sweep``: gait and coefficient sweeps, on local cores or a Dask cluster.

Examples::

    snakeocp sweep --model complex --grid alpha_deg=10:40:7 --grid omega_deg=60:180:5 \\
        --periods 20 --out lateral.jsonl --netcdf lateral.nc \\
        --heatmap mean_forward_velocity:alpha:omega=speed.png --pareto pareto.png
    snakeocp sweep --model control-oriented --random c_n=3:7 --random mu_n=0.2:0.6 \\
        --samples 200 --seed 1 --out mc.jsonl --scheduler tcp://10.0.0.5:8786

Grid values: ``NAME=v1,v2,...`` or ``NAME=START:STOP:COUNT`` (COUNT evenly spaced values,
both ends included). Random ranges: ``NAME=LOW:HIGH``. Names ending in ``_deg`` (``alpha``,
``omega``, ``beta``, ``offset``) take degrees (``alpha_deg``, ``offset_deg`` only for the
complex model); results are in SI units. The same command again resumes the sweep.

With ``--params fitted.toml`` (a gait schedule of ``snakeocp calibrate``) on the
control-oriented model, every point runs the schedule's coefficients and amplitude
map at its gait, the complex-model gait it stands for (``alpha_deg``, ``offset_deg``
in degrees of joint angle); powers in complex-model watts (``power_factor`` per point).
"""

from __future__ import annotations

import math

import numpy as np

from ._common import (Progress, add_json_flag, declared_model, emit_json, info,
                      record_resolved, warn_all)
from ._output import IMAGE_SUFFIXES, Output, atomic_write, check_outputs

#: the files this command writes (checked before the run, see snakeocp.cli._output);
#: --out is the resumable store, appended to point by point
OUTPUTS = {"out": Output((".jsonl",), kind="store"), "netcdf": Output((".nc",)),
           "export": Output((".csv", ".parquet")),
           "pareto": Output(IMAGE_SUFFIXES)}

_DEG = ("alpha", "omega", "beta", "offset")


def _split_assignment(text: str, option: str):
    if "=" not in text:
        raise ValueError(f"{option} must be NAME=VALUES, got {text!r}")
    name, values = text.split("=", 1)
    return name.strip(), values.strip()


def _number(text: str, option: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{option} {name}: {text!r} is not a number") from None


def _convert_name(name: str, model: str):
    """(SI name, factor) for a possibly ``_deg`` suffixed name."""
    if name.endswith("_deg"):
        base = name[:-4]
        if base not in _DEG:
            raise ValueError(f"{name}: only {', '.join(d + '_deg' for d in _DEG)} take "
                             "degrees")
        joint = declared_model(model).joint
        if base in ("alpha", "offset") and not joint.is_angle:
            raise ValueError(f"{name}: the {model} model's {base} is in {joint.unit}, not "
                             "an angle; give it as " + base)
        return base, math.pi / 180.0
    return name, 1.0


def parse_grid(texts, model: str) -> dict:
    """``{name: [values]}`` from ``--grid NAME=VALUES`` options (degrees converted).

    Args:
        texts: the option's values as given (None for none).
        model: the swept model's name (``_deg`` amplitudes need angular joints).
    """
    grid = {}
    for text in texts or []:
        name, values = _split_assignment(text, "--grid")
        name, factor = _convert_name(name, model)
        if values == "":
            raise ValueError(f"--grid {name}: the grid is empty, give at least one value")
        if ":" in values:
            parts = values.split(":")
            if len(parts) != 3:
                raise ValueError(f"--grid {name}: use START:STOP:COUNT, got {values!r}")
            a, b = (_number(z, "--grid", name) for z in parts[:2])
            count = _number(parts[2], "--grid", name)
            if count != int(count) or count < 1:
                raise ValueError(f"--grid {name}: COUNT must be an integer >= 1, got "
                                 f"{parts[2]!r}")
            if count > MAX_POINTS:              # refused before the values are made
                raise ValueError(f"--grid {name}: COUNT {parts[2]} is more than "
                                 f"{MAX_POINTS:,} points")
            vals = np.linspace(a, b, int(count)).tolist()
        else:
            vals = [_number(z, "--grid", name) for z in values.split(",") if z.strip()]
        if name in grid:
            raise ValueError(f"--grid {name} given twice")
        grid[name] = [v * factor for v in vals] if factor != 1.0 else vals
    total = math.prod(len(v) for v in grid.values())
    if total > MAX_POINTS:
        raise ValueError(f"--grid: {total:,} points, more than {MAX_POINTS:,} per sweep")
    return grid


def parse_random(texts, model: str) -> dict:
    """``{name: (low, high)}`` from ``--random NAME=LOW:HIGH`` options (degrees converted).

    Args:
        texts: the option's values as given (None for none).
        model: the swept model's name (``_deg`` amplitudes need angular joints).
    """
    rnd = {}
    for text in texts or []:
        name, values = _split_assignment(text, "--random")
        name, factor = _convert_name(name, model)
        parts = values.split(":")
        if len(parts) != 2:
            raise ValueError(f"--random {name}: use LOW:HIGH, got {values!r}")
        low, high = (_number(z, "--random", name) * factor for z in parts)
        if name in rnd:
            raise ValueError(f"--random {name} given twice")
        rnd[name] = (low, high)
    return rnd


def parse_fixed(texts, model: str) -> dict:
    """``{name: value}`` from ``--set NAME=VALUE`` options (degrees converted).

    Args:
        texts: the option's values as given (None for none).
        model: the swept model's name (``_deg`` amplitudes need angular joints).
    """
    out = {}
    for text in texts or []:
        name, value = _split_assignment(text, "--set")
        name, factor = _convert_name(name, model)
        if name in out:                 # omega and omega_deg alike: one would be dropped
            raise ValueError(f"--set {name} given twice")
        out[name] = _number(value, "--set", name) * factor
    return out


def _plot_target(text: str, option: str):
    if "=" not in text:
        raise ValueError(f"{option} must be ...=FILE, got {text!r}")
    spec, path = text.rsplit("=", 1)
    return spec, path


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser("sweep", help="sweep gaits and coefficients (local cores or Dask)",
                       description=__doc__.split("\n\n")[0],
                       epilog="Grid: NAME=v1,v2 or NAME=START:STOP:COUNT; random: "
                              "NAME=LOW:HIGH; _deg names take degrees.")
    p.add_argument("--model", required=True, choices=["complex", "control-oriented"])
    p.add_argument("--pattern", choices=["lateral", "eel"], default="lateral")
    p.add_argument("--grid", action="append", metavar="NAME=VALUES",
                   help="grid axis (repeatable); names: alpha, omega, beta, offset, N "
                        "(n_links), kp, kd, and the model's coefficients (current_x, "
                        "current_y [m/s], here or in --set/--random, switch the current on)")
    p.add_argument("--random", action="append", metavar="NAME=LOW:HIGH",
                   help="uniformly sampled parameter (repeatable); needs --samples")
    p.add_argument("--samples", type=int, default=0, help="number of random samples")
    p.add_argument("--seed", type=int, default=0, help="seed of the random samples")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="fix a parameter at VALUE instead of its default (repeatable)")
    p.add_argument("--params", metavar="FILE",
                   help="coefficient file in place of the model's preset (the base of "
                        "every point), or a gait schedule (snakeocp calibrate --schedule) "
                        "for the control-oriented model: its coefficients and amplitude "
                        "map at each point's gait, alpha_deg/offset_deg the complex "
                        "model's joint angles, powers in complex-model watts")
    p.add_argument("--controller", choices=["acceleration", "torque"],
                   default="acceleration")
    p.add_argument("--quadratic-drag", action="store_true",
                   help="complex model with [1]'s quadratic drag")
    p.add_argument("--periods", type=float, default=20.0,
                   help="gait periods simulated per point (default 20)")
    p.add_argument("--average-periods", type=int, default=4,
                   help="last periods the metrics average over (default 4)")
    p.add_argument("--samples-per-period", type=int, default=40)
    p.add_argument("--steady-tol", type=float, default=0.01,
                   help="relative period-to-period change counted as steady (default 0.01)")
    p.add_argument("--solver", choices=["idas", "cvodes"], default="idas",
                   help="integrator of the full closed loop, used with --no-compile or "
                        "--controller torque; compiled under the acceleration PD every "
                        "point integrates the reduced closed loop's body states with "
                        "DOP853 at --rtol/--atol instead (default: idas)")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-6)
    p.add_argument("--workers", type=int, help="local worker processes (default: all "
                                               "cores; 1: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://HOST:PORT) instead of local processes")
    p.add_argument("--connect-timeout", type=float, default=3.0,
                   help="seconds to wait for the scheduler (default 3)")
    p.add_argument("--out", required=True, metavar="FILE.jsonl",
                   help="result file, written point by point; an existing one is resumed")
    p.add_argument("--netcdf", metavar="FILE.nc", help="also write the labelled results")
    p.add_argument("--export", metavar="FILE.csv|FILE.parquet",
                   help="also write a table, one row per finished point (swept values, "
                        "status, metrics; CSV headers carry the units), for pandas and "
                        "spreadsheets")
    p.add_argument("--heatmap", action="append", metavar="METRIC:X:Y=FILE",
                   help="heat map of METRIC over swept X and Y (repeatable); metrics "
                        "as in the result file, e.g. mean_forward_velocity [m/s], "
                        "cost_of_transport (mean power / mean forward velocity [J/m]), "
                        "specific_cost_of_transport (mean absolute power / (robot mass "
                        "x mean forward velocity) [J/(kg m)])")
    p.add_argument("--pareto", metavar="FILE", help="speed-power scatter with Pareto front")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(p)
    p.set_defaults(func=run)


#: the largest number of random samples one sweep takes
MAX_POINTS = 1_000_000


def build_spec(args):
    """The :class:`~snakeocp.sweeps.SweepSpec` the parsed options describe.

    Args:
        args: the parsed ``sweep`` arguments.
    """
    from ..sweeps import SweepSpec

    options = {"quadratic_drag": True} if args.quadratic_drag else {}   # SweepSpec checks it
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    if args.samples > MAX_POINTS:      # refused before the samples are drawn
        raise ValueError(f"--samples {args.samples}: {args.samples:.3g} runs of {args.periods} "
                         f"periods each (at a few seconds per run, years of work); at most "
                         f"{MAX_POINTS:,} per sweep")
    schedule = _load_schedule(args)
    # with a schedule the gait is the complex model's: its joint angles take degrees
    joints = "complex" if schedule is not None else args.model
    grid = parse_grid(args.grid, joints)
    random = parse_random(args.random, joints)
    fixed = parse_fixed(args.set, joints)
    base = {**_file_base(args, set(grid) | set(random)), **fixed}
    if {"current_x", "current_y"} & (set(grid) | set(random) | set(fixed)):
        options["current"] = True        # a current the user names acts on the model
    return SweepSpec(model=args.model, pattern=args.pattern, grid=grid, random=random,
                     samples=args.samples, seed=args.seed, base=base,
                     periods=args.periods, average_periods=args.average_periods,
                     samples_per_period=args.samples_per_period,
                     steady_tol=args.steady_tol, controller=args.controller,
                     options=options, rtol=args.rtol, atol=args.atol, solver=args.solver,
                     schedule=None if schedule is None else schedule.to_dict())


def _load_schedule(args):
    """The gait schedule of ``--params`` (None without one); alpha and offset must
    then be given in degrees of the complex model's joint angle."""
    from ._schedule import load_schedule_arg

    schedule = load_schedule_arg(args)       # refuses one for the complex model
    if schedule is not None:
        for text in (args.grid or []) + (args.random or []) + (args.set or []):
            name = text.split("=", 1)[0].strip()
            if name in ("alpha", "offset"):
                raise ValueError(f"{name}: with a gait schedule (--params) give the gait "
                                 f"as the complex model's joint angle, {name}_deg")
    return schedule


def _file_base(args, swept) -> dict:
    """The coefficients of a plain ``--params`` file as base values (not those swept)."""
    from ..calibration.schedule import is_schedule_file

    if not args.params or is_schedule_file(args.params):
        return {}
    from ..coefficients import load_params

    params = load_params(args.params, args.model)
    values = dict(zip(params.SYMBOLS, (float(v) for v in params.vector())))
    values["n_links"] = params.n_links
    return {k: v for k, v in values.items() if k not in swept}


def _envelope_warnings(spec) -> None:
    """Warn, once per quantity with the worst point, where a scheduled sweep's gaits
    leave the schedule's envelope (:func:`snakeocp.validity.check_schedule`; each
    record also says ``inside_envelope``)."""
    from .. import validity
    from ..calibration.schedule import GaitPoint, Schedule

    sched = Schedule.from_dict(spec.schedule, "the sweep's schedule")
    found = []
    for i in range(spec.n_points):
        v = spec.settings(i)["values"]
        point = GaitPoint(spec.pattern, v["alpha"], v["omega"], v["beta"])
        found.append(validity.check_schedule(sched, point, n_links=int(v["n_links"]),
                                             kp=v["kp"], kd=v["kd"]))
    warn_all(validity.worst_of(found, spec.n_points, "sweep points"))


def _check_validity(spec) -> None:
    """Warn, once per quantity with the worst point, where the sweep's gaits leave the
    model's range (:mod:`snakeocp.validity`, on each point's reference motion)."""
    from .. import validity
    from ..gaits import Gait

    model = declared_model(spec.model)        # what the model declares (its joints)
    found, seen = [], {}
    for i in range(spec.n_points):
        s = spec.settings(i)
        v = s["values"]
        # the joint motion's shape does not depend on omega: one check per shape
        key = (s["pattern"], v["alpha"], v["beta"], v["offset"], v["n_links"],
               v.get("link_length"))
        if key not in seen:
            gait = Gait(s["pattern"], v["alpha"], v["omega"], v["beta"], v["offset"])
            seen[key] = validity.check_motion(
                model, validity.gait_motion(gait, int(v["n_links"])), v,
                what=f"point {i}'s gait")
        found.append(seen[key])
    warn_all(validity.worst_of(found, spec.n_points, "sweep points"))


def run(args) -> int:
    """Run (or resume) the sweep, then write the requested files and the summary;
    returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from ..sweeps import run_sweep
    from ..sweeps.summary import failure_reasons, fastest_point

    spec = build_spec(args)
    heatmaps = _heatmaps(args, spec)      # (metric, x, y, file), checked before the sweep
    _check_export(args.export)
    check_outputs(args, {"heatmap": Output(IMAGE_SUFFIXES), **OUTPUTS},
                  values={"heatmap": [h[-1] for h in heatmaps]})
    if spec.schedule is None:
        _check_validity(spec)
    else:               # the schedule's envelope takes precedence (as in every command)
        _envelope_warnings(spec)
    info(f"sweep of the {spec.model} model: {spec.n_points} points over "
         f"{', '.join(spec.swept)}; results in {args.out}")
    progress = Progress("sweep", enabled=not args.no_progress)
    res = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                    connect_timeout=args.connect_timeout, progress=progress)
    ds = res.dataset
    record_resolved(args, workers=res.workers if args.scheduler is None else None)
    if res.reused:
        info(f"resumed: {res.reused} points were already in {args.out}")
    summary = {"file": str(res.path), "model": spec.model, "n_points": res.n_points,
               "reused": res.reused, "computed": res.computed, "failed": res.failed,
               "steady": int(ds.steady_state.values.sum()),
               "executor": res.executor, "workers": res.workers,
               "wall_time": res.wall_time, "simulated_time": res.simulated_time,
               "sim_seconds_per_wall_second": (res.simulated_time / res.wall_time
                                               if res.computed else None),
               "fingerprint": spec.fingerprint()}
    if spec.schedule is not None:
        summary["schedule"] = {"file": args.params, "power_units": "complex-model W",
                               "gait_units": "complex-model joint angles"}
    best = fastest_point(ds, tuple(spec.random))
    if best is not None:
        summary["fastest_point"] = best
    failures = failure_reasons(ds)
    if failures:
        summary["failure_reasons"] = failures
        info(f"{res.failed} points failed; first reason: {failures[0]}")
    _write_files(args, ds, heatmaps, summary)
    if args.json:
        emit_json(summary)
    else:
        info(f"{res.computed} points computed, {res.reused} reused, {res.failed} failed, "
             f"{summary['steady']} steady; {res.wall_time:.1f} s on {res.workers} "
             f"{res.executor} worker(s)")
    return 0


def _heatmaps(args, spec) -> list:
    """``(metric, x, y, file)`` of every ``--heatmap``, checked against the spec."""
    from ..sweeps.plots import check_heatmap_axes

    heatmaps = []
    for target, path in [_plot_target(h, "--heatmap") for h in args.heatmap or []]:
        parts = target.split(":")
        if len(parts) != 3:
            raise ValueError(f"--heatmap must be METRIC:X:Y=FILE, got {target!r}")
        try:
            check_heatmap_axes(spec, *parts)
        except ValueError as err:
            raise ValueError(f"--heatmap {target}: {err}") from None
        heatmaps.append((*parts, path))
    return heatmaps


def _write_files(args, ds, heatmaps, summary) -> None:
    """The --netcdf, --export, --heatmap and --pareto files (each atomically)."""
    if args.netcdf:
        with atomic_write(args.netcdf) as tmp:
            ds.to_netcdf(tmp, engine="scipy")
        summary["netcdf"] = args.netcdf
        info(f"wrote {args.netcdf}")
    if args.export:
        _export(ds, args.export)
        summary["export"] = args.export
    if heatmaps or args.pareto:
        import matplotlib
        matplotlib.use("Agg")
        from ..sweeps import plots
        for metric, x, y, path in heatmaps:
            fig = plots.heatmap(ds, metric, x, y).figure
            with atomic_write(path) as tmp:
                fig.savefig(tmp, dpi=120, bbox_inches="tight")
            info(f"wrote {path}")
        if args.pareto:
            fig = plots.speed_power_scatter(ds).figure
            with atomic_write(args.pareto) as tmp:
                fig.savefig(tmp, dpi=120, bbox_inches="tight")
            info(f"wrote {args.pareto}")


def _check_export(path) -> None:
    """Refuse ``--export x.parquet`` up front when no Parquet writer is installed."""
    if path and path.lower().endswith(".parquet"):
        import importlib.util
        if not any(importlib.util.find_spec(m) for m in ("pyarrow", "fastparquet")):
            raise ValueError(f"--export {path}: writing Parquet needs pyarrow "
                             "(pip install pyarrow); write a .csv instead")


def _export(ds, path) -> None:
    """Write the finished points as a table (``--export``): CSV with units in the
    headers (``mean_forward_velocity [m/s]``), or Parquet."""
    from ..sweeps import results_table

    table = results_table(ds)
    with atomic_write(path) as tmp:
        if str(path).lower().endswith(".parquet"):
            table.to_parquet(tmp, index=False)
        else:
            units = table.attrs["units"]
            table.columns = [f"{c} [{units[c]}]" if units.get(c) else c for c in table.columns]
            table.to_csv(tmp, index=False)
    info(f"wrote {path} ({len(table)} points)")
