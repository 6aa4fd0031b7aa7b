"""Fig. 1: the mapping from sideways link motion to forward propulsion.

(a) F_xy^a(theta) for several mu_n, (b) F_xy^d(theta) for several c_n with c_t = 1,
theta from -90 to 90 deg, read off the complex model's fluid-force function.

    python studies/fig1_propulsive_force_maps.py --out out/fig1
"""
import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from snakeocp.analysis.properties import check_property_2_map, check_property_3, force_maps  # noqa: E402
from snakeocp.plotting import apply_style  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/fig1")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    apply_style()
    th = np.linspace(-math.pi / 2, math.pi / 2, 361)
    fig, (ax_a, ax_d) = plt.subplots(1, 2, figsize=(9, 3.6))
    for mu in (0.1, 0.2, 0.3957, 0.8):
        ax_a.plot(np.degrees(th), force_maps(th, 1.0, 2.0, mu)["F_a_xy"], label=f"mu_n = {mu:g} kg")
    for cn in (1.0, 2.0, 4.2, 8.0):
        ax_d.plot(np.degrees(th), force_maps(th, 1.0, cn, 0.3957)["F_d_xy"],
                  label=f"c_n = {cn:g} N s/m")
    ax_a.set(xlabel="theta_i [deg]", ylabel="F_xy^a [kg]", title="(a) added mass")
    ax_d.set(xlabel="theta_i [deg]", ylabel="F_xy^d [N s/m]", title="(b) drag, c_t = 1 N s/m")
    for ax in (ax_a, ax_d):
        ax.axvline(45, color="k", lw=0.5, ls=":")
        ax.axvline(-45, color="k", lw=0.5, ls=":")
        ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(out / "fig1_propulsive_force_maps.png")
    checks = {"property_2": check_property_2_map(0.2639, 4.2, 0.3957).measured,
              "property_3": check_property_3(0.2639, 4.2, 0.3957).measured}
    print(json.dumps(checks))


if __name__ == "__main__":
    main()
