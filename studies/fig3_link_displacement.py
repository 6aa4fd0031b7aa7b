"""Fig. 3: relative displacement of the centres of links 3 and 4 (Proposition 2).

Complex model swimming straight (phi_0 = 0, alpha = 30 deg, omega = 120 deg/s,
beta = 40 deg), along and normal to the forward direction.

    python studies/fig3_link_displacement.py --out out/fig3
"""
import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from snakeocp.analysis.properties import check_proposition_2, link_separation  # noqa: E402
from snakeocp.gaits import Gait  # noqa: E402
from snakeocp.models import make_model  # noqa: E402
from snakeocp.params import ComplexParams  # noqa: E402
from snakeocp.plotting import apply_style  # noqa: E402
from snakeocp.simulate import simulate  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/fig3")
    ap.add_argument("--alpha-deg", type=float, default=30.0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    apply_style()
    model = make_model("complex")
    spacing = 2 * ComplexParams.paper().half_length
    fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
    summary = {}
    for col, pattern in enumerate(("lateral", "eel")):
        g = Gait(pattern, math.radians(args.alpha_deg), math.radians(120), math.radians(40))
        traj = simulate(model, g, timepts=np.linspace(0, 30, 3001))
        sep = link_separation(traj, (18.0, 30.0), 3, 4)
        chk = check_proposition_2(sep, spacing)
        summary[pattern] = dict(chk.measured, holds=bool(chk))
        axes[0, col].plot(sep["t"], sep["tangential"])
        half = 0.5 * np.ptp(sep["normal"])            # same scale as the normal panel
        axes[0, col].set_ylim(chk.measured["tangential_mean"] - half,
                              chk.measured["tangential_mean"] + half)
        axes[0, col].set(ylabel="along forward direction [m]", title=pattern)
        axes[1, col].plot(sep["t"], sep["normal"])
        axes[1, col].set(xlabel="t [s]", ylabel="normal to forward direction [m]")
    fig.suptitle("position of link 4 relative to link 3")
    fig.tight_layout()
    fig.savefig(out / "fig3_link_displacement.png")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
