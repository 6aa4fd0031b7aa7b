"""Per-step solve times of the MPC (issue 16's timing line), one JSON object on stdout.

    python benchmarks/mpc.py                    # every solver, 30 s closed loops
    python benchmarks/mpc.py --solvers rti --t-final 60

Setting: N = 10 links, control rate 10 Hz, horizon one gait period of the RAM
2016 gait (3 s at 120 deg/s: 30 stages), path objective with the current
V = (0, 0.05) m/s, the complex model as the plant from the RAM 2016 start.
For each solver: median, 95th percentile and max of the per-step wall-clock
solve time and of its process CPU time (the first, cold solve left out and
reported on its own), iterations and failures. The solver code is compiled and
cached (snakeocp.compiled; the first run of a solver pays gcc, reported as
``build_time``). The 1-, 5- and 15-minute load averages before and after are
reported: other processes share the machine, and wall time grows with them;
so is the process's niceness (``nice -n -10 python benchmarks/mpc.py`` gives the
controller the priority a real-time loop would have on a shared machine).

``fixed_step``: fatrop against IPOPT on one fixed step (the prediction from
the RAM 2016 start, compiled code), and IPOPT restarted at fatrop's solution
(the NLP is not convex: two solvers from one start may end in different local
minima; restarted there, IPOPT stays when it is a KKT point of the same
problem). The RTI (one iteration) is compared by its closed loop instead.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np


def _closed_loop(solver: str, t_final: float) -> dict:
    from snakeocp.models import make_model
    from snakeocp.mpc import MpcSettings, PredictionSolver, run_mpc, transcribe
    from snakeocp.params import paper_params
    from dataclasses import replace

    pred = make_model("control-oriented",
                      replace(paper_params("control-oriented", 10), current=(0.0, 0.05)),
                      current=True)
    plant = make_model("complex", replace(paper_params("complex", 10), current=(0.0, 0.05)),
                       added_mass="kirchhoff", current=True)
    settings = MpcSettings(nlp_solver=solver)
    t0 = time.perf_counter()
    PredictionSolver(transcribe(pred, settings), settings)     # build or load the code
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = run_mpc(plant, pred, settings, t_final=t_final, raise_on_failure=False)
    wall = time.perf_counter() - t0
    s = res.summary()
    keep = ("median_solve_time", "p95_solve_time", "max_solve_time", "median_cpu_time",
            "p95_cpu_time", "max_cpu_time", "first_solve_time", "iterations_median",
            "iterations_max", "steps", "failures", "cross_track_error", "mean_power")
    return {**{k: s[k] for k in keep}, "build_time": build, "run_wall_time": wall,
            "realtime_factor": t_final / wall}


def _fixed_step() -> dict:
    from dataclasses import replace

    from snakeocp.guidance import start_state
    from snakeocp.models import make_model
    from snakeocp.mpc import (MpcSettings, PredictionSolver, gait_vector, initial_plan,
                              power_parameters, transcribe)
    from snakeocp.mpc.loop import RAM2016_GAIT
    from snakeocp.params import paper_params

    pred = make_model("control-oriented",
                      replace(paper_params("control-oriented", 10), current=(0.0, 0.05)),
                      current=True)
    out, sols, solvers = {}, {}, {}
    for solver in ("ipopt", "fatrop"):
        s = MpcSettings(nlp_solver=solver, tol=1e-8, max_iter=300, power_budget=0.32,
                        power_scale=4.08)
        tr = transcribe(pred, s)
        lay = tr.layout
        P = np.zeros(lay["size"].stop)
        x0 = start_state(pred, (0.0, 1.97), math.radians(-88.3))
        P[lay["x_init"]] = x0
        P[lay["p"]] = pred.default_params
        P[lay["gait"]] = gait_vector(RAM2016_GAIT, pred)
        P[lay["weights"]] = s.weights.vector()
        P[lay["energy_budget"]], P[lay["stage_power"]] = power_parameters(s, s.power_scale)
        w0 = initial_plan(tr, pred, s, x0, P, RAM2016_GAIT)
        solvers[solver] = PredictionSolver(tr, s)
        sols[solver] = sol = solvers[solver].solve(w0, P)
        out[solver] = {"status": str(sol.status), "cost": sol.cost,
                       "iterations": sol.iterations, "wall_time": sol.wall_time}
    # the NLP is not convex: IPOPT started at fatrop's point says whether that point
    # is a KKT point of the same problem (it then stays there)
    again = solvers["ipopt"].solve(sols["fatrop"].w, P)
    _, a_again = tr.split(again.w)
    out["ipopt_from_fatrop"] = {"status": str(again.status), "cost": again.cost,
                                "iterations": again.iterations}
    _, a_ref = tr.split(sols["ipopt"].w)
    _, a_fat = tr.split(sols["fatrop"].w)
    out["fatrop_minus_ipopt_cost_relative"] = abs(sols["fatrop"].cost - sols["ipopt"].cost) / \
        abs(sols["ipopt"].cost)
    out["fatrop_minus_ipopt_max_acceleration"] = float(np.max(np.abs(a_fat - a_ref)))
    out["ipopt_from_fatrop_minus_fatrop_max_acceleration"] = float(np.max(np.abs(a_again
                                                                                 - a_fat)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solvers", nargs="+", default=["rti", "fatrop", "ipopt"])
    ap.add_argument("--t-final", type=float, default=30.0)
    ap.add_argument("--no-fixed-step", action="store_true")
    args = ap.parse_args()
    out = {"load_average_before": list(os.getloadavg()), "cpu_count": os.cpu_count(),
           "nice": os.nice(0),
           "t_final": args.t_final, "links": 10, "rate": 10.0, "stages": 30}
    for solver in args.solvers:
        out[solver] = _closed_loop(solver, args.t_final)
    if not args.no_fixed_step:
        out["fixed_step"] = _fixed_step()
    out["load_average_after"] = list(os.getloadavg())
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
