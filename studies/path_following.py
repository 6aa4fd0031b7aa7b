"""Path following with LOS and integral LOS on both models (issue 13).

    python studies/path_following.py [--quick] [--out out/path_following]

From the RAM 2016 start (at rest, CM at (0, 1.97) m, heading -88.3 deg, joint
PD k_p = 200, k_d = 50, the default design: look-ahead 3 robot lengths, heading
through a notch at the gait frequency): the eel-like 40 deg and lateral 30 deg
gaits on both models, overlaid; LOS against ILOS under the
current V = (0, 0.05) m/s; and a map of the convergence time over the
look-ahead distance (0.5 to 4 robot lengths) and the ILOS gain sigma. Numbers
go to stdout and ``summary.json``, figures to ``--out``. ``--quick`` runs the
control-oriented map only, on a 4 x 2 grid, and shorter horizons.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from snakeocp._json import to_jsonable  # noqa: E402
from snakeocp.guidance import robot_length  # noqa: E402
from snakeocp.guidance.experiments import (convergence_map, path_following_setup,  # noqa: E402
                                           run_setup)

MODELS = ("complex", "control-oriented")
CURRENT = (0.0, 0.05)


def ram2016(pattern, t_final, summary, axes):
    """Both models from the RAM start with LOS: CM paths and period-mean errors."""
    for model in MODELS:
        s = path_following_setup(model, pattern=pattern)
        res = run_setup(s, t_final=t_final)
        tc = res.convergence_time()
        summary[f"ram2016_{pattern}_{model}"] = {**res.summary(), "design_speed": s.speed,
                                                 "lookahead": s.law.lookahead}
        print(f"  {pattern:<8} {model:<17} U = {s.speed:.4f} m/s  converged at "
              f"{tc if tc is None else round(tc, 2)} s")
        cm = res.trajectory.cm_position
        axes[0].plot(cm[:, 0], cm[:, 1], label=f"{model}")
        axes[1].plot(res.t, res.period_mean_cross_track, label=f"{model}")
    axes[0].axhline(0.0, color="tab:green", ls="--", lw=0.8)
    axes[0].set(xlabel="x [m]", ylabel="y [m]", title=f"RAM 2016 start, {pattern}, LOS")
    axes[1].axhspan(-0.05, 0.05, color="0.9")
    axes[1].set(xlabel="t [s]", ylabel="period-mean e [m]", xlim=(0, t_final))
    axes[0].legend(fontsize=7)


def current(t_final, summary, ax):
    """LOS against ILOS under the cross current, both models."""
    for model in MODELS:
        for guidance, ls in (("los", "--"), ("ilos", "-")):
            s = path_following_setup(model, guidance=guidance, current=CURRENT)
            res = run_setup(s, t_final=t_final)
            out = res.summary()
            summary[f"current_{model}_{guidance}"] = out
            tc = out["convergence_time"]
            print(f"  {model:<17} {guidance:<4}: end period-mean e = "
                  f"{out['cross_track_error']:+.4f} m, converged at "
                  f"{tc if tc is None else round(tc, 2)} s")
            ax.plot(res.t, res.period_mean_cross_track, ls, label=f"{model}, {guidance}")
    ax.axhspan(-0.05, 0.05, color="0.9")
    ax.set(xlabel="t [s]", ylabel="period-mean e [m]",
           title=f"current V = {CURRENT} m/s")
    ax.legend(fontsize=7)


def conv_map(model, lengths, sigmas, t_final, summary, ax):
    """Convergence time over look-ahead (robot lengths) and sigma (ILOS, current)."""
    s = path_following_setup(model, guidance="ilos", current=CURRENT)
    L = robot_length(s.model)
    tmap = convergence_map(s, [k * L for k in lengths], sigmas, t_final=t_final)
    summary[f"map_{model}"] = {"lookahead_robot_lengths": list(lengths),
                               "sigma": list(sigmas), "convergence_time": tmap.tolist(),
                               "design_speed": s.speed}
    im = ax.pcolormesh(np.arange(len(sigmas) + 1), np.arange(len(lengths) + 1),
                       np.ma.masked_invalid(tmap), shading="flat")
    ax.set_xticks(np.arange(len(sigmas)) + 0.5, [f"{v:.3g}" for v in sigmas])
    ax.set_yticks(np.arange(len(lengths)) + 0.5, [f"{v:g}" for v in lengths])
    ax.set(xlabel="sigma [m/s]", ylabel="look-ahead [robot lengths]",
           title=f"{model}: ILOS convergence time [s]")
    plt.colorbar(im, ax=ax)
    print(f"  {model}: convergence time [s], rows Delta/L = {list(lengths)}, columns "
          f"sigma = {[round(v, 4) for v in sigmas]}")
    for k, row in zip(lengths, tmap):
        print(f"    {k:4.1f}  " + "  ".join(f"{v:7.1f}" for v in row))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small map, short horizons")
    ap.add_argument("--out", default="out/path_following", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"quick": args.quick, "current": CURRENT}

    print("RAM 2016 scenario, LOS:")
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for k, pattern in enumerate(("eel", "lateral")):
        ram2016(pattern, 120.0 if args.quick else 250.0, summary, axes[:, k])
    fig.tight_layout()
    fig.savefig(out / "ram2016.png", dpi=110)

    print("LOS against ILOS under the current:")
    fig, ax = plt.subplots(figsize=(6, 4))
    current(250.0 if args.quick else 500.0, summary, ax)
    fig.tight_layout()
    fig.savefig(out / "current.png", dpi=110)

    print("convergence map:")
    lengths = (0.5, 1.0, 2.0, 4.0) if args.quick else (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)
    models = ("control-oriented",) if args.quick else MODELS
    fig, axes = plt.subplots(1, len(models), figsize=(5.5 * len(models), 4), squeeze=False)
    for ax, model in zip(axes[0], models):
        U = path_following_setup(model).speed
        sigmas = (U / 8, U / 4) if args.quick else (U / 16, U / 8, U / 4, U / 2, U)
        conv_map(model, lengths, sigmas, 250.0 if args.quick else 500.0, summary, ax)
    fig.tight_layout()
    fig.savefig(out / "convergence_map.png", dpi=110)

    (out / "summary.json").write_text(json.dumps(to_jsonable(summary), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
