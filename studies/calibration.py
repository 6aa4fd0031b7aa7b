"""Both models before and after calibration on held-out gaits (Figs. 5/6 layout).

Usage::

    python studies/calibration.py [--data FILE.nc] [--params FIT.toml] [--out DIR]

Without ``--params`` the study fits the default gait set first (``snakeocp
calibrate`` does the same and writes the coefficient file). Without ``--data``
the default gait set is simulated. One figure per held-out gait: the complex
model, the control-oriented model with the paper's coefficients and with the
fitted ones.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from snakeocp.calibration import CalibrationData, fit, gait_set, generate_data  # noqa: E402
from snakeocp.calibration.data import PAPER_AMPLITUDE_MAP  # noqa: E402
from snakeocp.calibration.report import (amplitude_map_from_file, simulate_run,  # noqa: E402
                                         trajectory_errors)
from snakeocp.coefficients import load_params  # noqa: E402
from snakeocp.models import complex_model  # noqa: E402
from snakeocp.params import ComplexParams, ControlOrientedParams  # noqa: E402
from snakeocp.plotting import plot_comparison  # noqa: E402
from snakeocp.simulate import simulate  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="calibration data (.nc); generated if missing")
    ap.add_argument("--params", help="fitted coefficient file (.toml/.json)")
    ap.add_argument("--out", default="studies/out/calibration", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    if args.data and Path(args.data).exists():
        data = CalibrationData.from_netcdf(args.data)
    else:
        data = generate_data(gait_set("default"))
        if args.data:
            data.to_netcdf(args.data)
    n = data.n_links
    paper = ControlOrientedParams.paper(n).coefficients()
    if args.params:
        fitted = load_params(args.params, "control-oriented", n_links=n).coefficients()
        kmap, gmap = amplitude_map_from_file(args.params)
    else:
        res = fit(data)
        fitted, kmap, gmap = res.coefficients, res.amplitude_map, res.amplitude_exponent

    cx = complex_model(ComplexParams.paper(n))
    summary = {"fitted": fitted, "amplitude_map": kmap, "amplitude_exponent": gmap,
               "held_out": {}}
    held_out = {"paper": [], "fitted": []}       # control-oriented runs, kept for the errors
    for run in data.test:
        tr_cx = simulate(cx, run.spec.gait(), run.spec.controller, timepts=run.t)
        tr_paper = simulate_run(run, paper, PAPER_AMPLITUDE_MAP, n)
        tr_fit = simulate_run(run, fitted, kmap, n, gmap)
        held_out["paper"].append(tr_paper)
        held_out["fitted"].append(tr_fit)
        fig = plot_comparison([tr_cx, tr_paper, tr_fit],
                              title=f"held-out gait {run.spec.name}",
                              labels=["complex model", "control-oriented, paper coefficients",
                                      "control-oriented, fitted"])
        for ax in fig.axes:                      # tell the two control-oriented runs apart
            lines = ax.get_lines()
            if len(lines) >= 3:
                lines[2].set_color("tab:green")
                lines[2].set_linestyle("-.")
        fig.axes[0].legend(loc="best")
        path = out / f"calibration_{run.spec.name}.png"
        fig.savefig(path, dpi=120)
        print(f"wrote {path}")
    for label, trajectories in held_out.items():
        summary["held_out"][label] = trajectory_errors(data, data.test, trajectories)
    (out / "calibration_summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"wrote {out / 'calibration_summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
