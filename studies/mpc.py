"""Model predictive control against ILOS and against the gait optimum (issue 16).

    python studies/mpc.py [--quick] [--out out/mpc]

1. Path following of the x axis from the RAM 2016 start (at rest, CM at
   (0, 1.97) m, heading -88.3 deg) under the current V = (0, 0.05) m/s on the
   complex plant: MPC (real-time iteration, 10 Hz, one gait period of
   horizon) against ILOS (issue 13's defaults): period-mean cross-track error,
   convergence times, mean powers. The same MPC on the control-oriented plant.
2. Economic MPC (maximise the mean forward velocity under 0.195 W) on the
   complex plant in still water, on the joint accelerations and on the gait
   parameters (``decision="gait"``); compare with the best sinusoidal gait of
   ``snakeocp optimise-gait --model complex --objective speed --power-budget
   0.195`` (pass its JSON with ``--optimum FILE``).

Numbers go to stdout and ``summary.json``, figures to ``--out``. ``--quick``
shortens every run (60 s).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from snakeocp._json import to_jsonable  # noqa: E402
from snakeocp.guidance import period_mean  # noqa: E402
from snakeocp.mpc import ilos_scenario, path_scenario, speed_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/mpc")
    ap.add_argument("--optimum", metavar="FILE.json",
                    help="the JSON of snakeocp optimise-gait for the speed comparison")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_path = 60.0 if args.quick else 300.0
    t_speed = 60.0 if args.quick else 180.0
    summary = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for plant in ("complex", "control-oriented"):
        res = path_scenario(plant=plant, t_final=t_path)
        summary[f"mpc_path_{plant}"] = res.summary()
        mean = period_mean(res.trajectory.t, res.cross_track_error, res.period)
        axes[0].plot(res.trajectory.t, mean, label=f"MPC, {plant} plant")
        print(f"MPC path, {plant:<17} converged at {res.summary()['convergence_time']} s, "
              f"mean power {res.summary()['mean_power']:.4f} W, median solve "
              f"{res.summary()['median_solve_time'] * 1e3:.2f} ms")
    ilos = ilos_scenario(t_final=t_path)
    axes[0].plot(ilos["t"], ilos["period_mean_cross_track"], label="ILOS, complex")
    summary["ilos_path_complex"] = {k: v for k, v in ilos.items()
                                    if k not in ("t", "period_mean_cross_track")}
    print(f"ILOS path, complex           converged at {ilos['convergence_time']} s, mean "
          f"power {ilos['mean_power']:.4f} W")
    axes[0].axhspan(-0.05, 0.05, color="0.9")
    axes[0].set(xlabel="t [s]", ylabel="period-mean cross-track error [m]",
                title="RAM 2016 start, V = (0, 0.05) m/s")
    axes[0].legend()
    for decision in ("acceleration", "gait"):
        res = speed_scenario(t_final=t_speed, decision=decision)
        s = res.summary()
        summary[f"mpc_speed_complex_{decision}"] = s
        axes[1].plot(res.trajectory.t, res.trajectory.forward_velocity, lw=0.5,
                     label=f"economic MPC on the {decision}, complex plant")
        print(f"MPC speed on the {decision}, complex: {s['mean_forward_velocity_last_60s']:.4f}"
              f" m/s over the last 60 s at {s['mean_power_last_60s']:.4f} W")
    if args.optimum:
        opt = json.loads(Path(args.optimum).read_text())
        summary["optimise_gait"] = {k: opt.get(k) for k in ("pattern", "alpha", "omega", "beta",
                                                            "mean_forward_velocity",
                                                            "mean_power")}
        axes[1].axhline(opt["mean_forward_velocity"], color="k", ls="--",
                        label="best sinusoidal gait (0.195 W)")
    axes[1].set(xlabel="t [s]", ylabel="forward velocity [m/s]", title="economic MPC")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(out / "mpc.png", dpi=120)
    (out / "summary.json").write_text(json.dumps(to_jsonable(summary), indent=1))
    print(f"wrote {out / 'summary.json'} and {out / 'mpc.png'}")


if __name__ == "__main__":
    main()
