"""``snakeocp animate``: a GIF (or MP4) of a swimming robot, one model or both."""

from __future__ import annotations

import math
from pathlib import Path

from ..params import MODEL_NAMES
from ._common import (Progress, add_json_flag, check_validity, emit_json, info,
                      record_resolved, warn)
from ._output import Output, atomic_write, partial_path
from .simulate import add_gait_arguments, integrator_options, record_integrator, resolve_run

#: gait options whose unit depends on the model (rad or m): not allowed with --both
_MODEL_UNIT_OPTIONS = ("alpha", "alpha_deg", "offset")


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser(
        "animate", help="animate a simulated robot (GIF, or MP4 where ffmpeg exists)",
        description="Simulate a gait or a paper scenario and animate the robot to scale: "
                    "links, head (link N, orange dot), CM trace and time. With --both the "
                    "complex and the control-oriented model are shown side by side.")
    add_gait_arguments(p)
    for action in p._actions:               # --model is not needed with --both
        if action.dest == "model":
            action.required = False
            action.help = "which model to simulate (required unless --both)"
    p.add_argument("--both", action="store_true",
                   help="simulate both models (use with --scenario) and show them side by side")
    p.add_argument("--out", default="out/animation.gif", metavar="FILE",
                   help="animation file, .gif or .mp4 (default out/animation.gif)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--speedup", type=float, default=10.0,
                   help="simulated seconds per second of animation (default 10)")
    p.add_argument("--t-start", type=float, help="first simulated time shown [s] (default 0)")
    p.add_argument("--t-end", type=float, help="last simulated time shown [s] (default t_final)")
    p.add_argument("--view", type=float, default=3.0,
                   help="side of the square view that follows the CM [m] (default 3; "
                        "0 shows the whole path)")
    p.add_argument("--dpi", type=int, default=80, help="resolution of the frames (default 80)")
    p.add_argument("--snapshot", type=float, action="append", metavar="T",
                   help="also save the frame nearest to time T [s] as PNG next to --out; "
                        "repeatable")
    p.add_argument("--path", metavar="line|FILE.toml",
                   help="draw this path ('line': the x axis, or a waypoint file as for "
                        "follow-path); with --guidance the robot follows it")
    p.add_argument("--guidance", choices=["los", "ilos"],
                   help="follow --path (default the x axis) from the RAM 2016 start with "
                        "LOS or integral LOS, as snakeocp follow-path does")
    add_json_flag(p)
    p.set_defaults(func=run)


def _follow(args, model_name, path):
    from ..guidance.experiments import path_following_setup, run_setup

    if args.current is not None and args.added_mass != "paper":
        info("note: under --guidance the complex model with a current is the Kirchhoff plant")
    setup = path_following_setup(model_name, pattern=args.pattern or "eel",
                                 alpha_deg=args.alpha_deg, guidance=args.guidance,
                                 current=args.current)
    res = run_setup(setup, t_final=args.t_final or 120.0, path=path,
                    raise_on_failure=False, progress=Progress(f"follow path {model_name}"))
    check_validity(setup.model, res.trajectory)
    return res.trajectory


def _simulate(args, model_name, path=None):
    from ..simulate import simulate

    if args.guidance:
        return _follow(args, model_name, path)
    args.model = model_name
    model, gait, ctrl, timepts, params, _, _ = resolve_run(args, record=not args.both)
    prog = Progress(f"simulate {model.name}", enabled=True)
    turn_drag = (getattr(args, "schedule_details", None) or {}).get("turn_drag", 0.0)
    extra = {}
    if turn_drag:          # the schedule's c_t depends on the offset: one run per segment
        from ..calibration.scheduled_run import simulate_scheduled as simulate

        extra = {"turn_drag": turn_drag}
    traj = simulate(model, gait, ctrl, timepts=timepts, params=params,
                    **integrator_options(args), progress=prog, raise_on_failure=False,
                    **extra)
    if not args.both:
        record_integrator(args, traj)
    if not traj.success:
        warn(f"{traj.message}; animating what was computed")
    check_validity(model, traj, scheduled=getattr(args, "schedule_details", None) is not None)
    return traj


#: the files this command writes (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output((".gif", ".mp4"), create_parents=True)}


def _check_sizes(args) -> None:
    """Refuse frame rates, sizes and snapshot times out of range (before simulating)."""
    if not (math.isfinite(args.fps) and 0.1 <= args.fps <= 240.0):   # GIF: <= 65 s a frame
        raise ValueError(f"--fps must be in [0.1, 240], got {args.fps!r}")
    for name, value, lo, hi in (("--speedup", args.speedup, 0.0, 1e6),
                                ("--dpi", args.dpi, 0.0, 1200.0)):
        if not (math.isfinite(value) and lo < value <= hi):
            raise ValueError(f"{name} must be in ({lo:g}, {hi:g}], got {value!r}")
    for ts in args.snapshot or []:
        if not math.isfinite(ts) or ts < 0:
            raise ValueError(f"--snapshot must be a time >= 0 s, got {ts!r}")
    if args.view < 0:
        raise ValueError(f"--view must be >= 0 m, got {args.view}")


def run(args) -> int:
    """Simulate, animate and write the animation (and snapshots); returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..animation import animate, save_animation

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"--out must end in .gif or .mp4, got {args.out!r}")
    from ..animation import can_write
    if not can_write(out.suffix.lower()):            # before any simulation
        what = "ffmpeg (not found on PATH)" if out.suffix.lower() == ".mp4" else "Pillow"
        raise ValueError(f"--out {out}: writing {out.suffix} needs {what}; write a .gif instead")
    if args.both:
        clash = [f"--{k.replace('_', '-')}" for k in _MODEL_UNIT_OPTIONS
                 if getattr(args, k) is not None]
        if clash:
            raise ValueError(f"{', '.join(clash)} are in model units (rad or m) and cannot "
                             f"be shared by both models; use --scenario with --both")
        if args.model is not None:
            info("note: --both given, ignoring --model")
        models = list(MODEL_NAMES)
    elif args.model is None:
        raise ValueError("give --model (complex or control-oriented) or --both")
    else:
        models = [args.model]
    _check_sizes(args)
    path = None
    if args.path or args.guidance:
        from .follow_path import path_argument
        path = path_argument(args.path or "line")
    trajs = [_simulate(args, m, path) for m in models]
    if not all(t.success for t in trajs):          # a failed run goes beside the asked name
        if any(len(t.t) < 2 for t in trajs):
            info("snakeocp animate: the simulation failed before its second sample; "
                 "nothing to animate, nothing written")
            return 1
        out = partial_path(out)
    fig, anim = animate(trajs, fps=args.fps, speedup=args.speedup, t_start=args.t_start,
                        t_end=args.t_end, view=args.view or None, dpi=args.dpi, path=path,
                        title=f"scenario {args.scenario}" if args.scenario else "")
    n = len(anim.frame_times)
    record_resolved(args, t_start=float(anim.frame_times[0]), t_end=float(anim.frame_times[-1]))
    snaps = []
    step = args.speedup / args.fps            # simulated seconds between two frames
    for ts in args.snapshot or []:
        if not (anim.frame_times[0] - step <= ts <= anim.frame_times[-1] + step):
            raise ValueError(f"--snapshot {ts:g} s lies outside the animated span "
                             f"{anim.frame_times[0]:g}-{anim.frame_times[-1]:g} s")
    for ts in args.snapshot or []:
        k = int(abs(anim.frame_times - ts).argmin())
        path = out.with_name(f"{out.stem}_t{anim.frame_times[k]:07.2f}.png")
        path.parent.mkdir(parents=True, exist_ok=True)
        anim.update_frame(k)
        with atomic_write(path) as tmp:
            fig.savefig(tmp)
        snaps.append(str(path))
        info(f"wrote {path}")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(out) as tmp:
        save_animation(fig, anim, tmp, fps=args.fps, progress=Progress(f"write {out.name}"))
    plt.close(fig)
    info(f"wrote {out} ({n} frames, {n / args.fps:.1f} s at {args.fps:g} frames/s, "
         f"t = {anim.frame_times[0]:g}-{anim.frame_times[-1]:g} s)")
    if args.json:
        emit_json({"output_file": str(out), "frames": n, "fps": args.fps,
                   "speedup": args.speedup, "duration": n / args.fps,
                   "t_start": float(anim.frame_times[0]), "t_end": float(anim.frame_times[-1]),
                   "models": models, "snapshots": snaps,
                   "status": {t.model: t.status for t in trajs}})
    return 0 if all(t.success for t in trajs) else 1
