"""The hot paths compiled against ``--no-compile``, each side in its own process.

    python benchmarks/hotpaths.py            # sweep, Floquet, calibration; one JSON object
    python benchmarks/hotpaths.py --quick    # 27-gait sweep, small calibration designs

``benchmarks/run.py`` runs this too (its ``hot_paths`` entry). Every ratio is
of two timings taken in this run, on this machine, in fresh processes that share
one temporary cache folder, so each side runs as a user runs it:

* ``sweep``: a complex-model sweep (N = 10, a grid of alpha, omega, beta, 5
  periods per gait, 20 samples per period) on one worker; simulated seconds
  per wall second around ``run_sweep``, with ``SNAKEOCP_NO_COMPILE=1`` (IDAS
  on the full loop) and compiled (the body states of the reduced closed loop on
  DOP853, ``snakeocp.sweeps.reduced``; cache warm: a first compiled process has
  compiled the body loop's ODE and sample map);
* ``floquet``: ``find_periodic_orbit`` (Newton shooting, IDAS at tolerance
  1e-11) at the Fig. 5 gait without offsets, both models, the second call in
  the process (model and period map built or loaded by the first). The
  monodromy: IDAS's forward sensitivities on the VM; compiled, the reduced
  closed loop's variational equations (control-oriented,
  ``snakeocp.analysis.reduced_monodromy``) or adjoint sensitivities on the
  compiled DAE (complex);
* ``calibrate``: the default calibration, ``snakeocp calibrate --json --out
  FILE`` (the gait schedule: 80 training and 16 held-out gaits; ``--quick``:
  ``--train-sobol 1 --heldout-interior 0``, 18 and 12) as a whole process: VM,
  the first compiled run (cold cache: what compiling costs on top) and a warm
  compiled run, and the largest difference of any number in the two JSON
  objects;
* ``calibrate_constant``: the constant fit, ``snakeocp calibrate --constant
  --gait-set default`` (``small`` with ``--quick``), the same three runs, and
  the largest relative difference of its fitted coefficients.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

def sweep_spec(n_per_axis: int):
    """The benchmark sweep (also ``run.py``'s): complex model, N = 10, ``n_per_axis``
    values each of alpha 5-40 deg, omega 60-180 deg/s, beta 10-80 deg, 5 periods a
    gait, the last 2 averaged, 20 samples a period."""
    import numpy as np

    from snakeocp.sweeps import SweepSpec

    n = n_per_axis
    return SweepSpec(model="complex",
                     grid={"alpha": np.radians(np.linspace(5, 40, n)).tolist(),
                           "omega": np.radians(np.linspace(60, 180, n)).tolist(),
                           "beta": np.radians(np.linspace(10, 80, n)).tolist()},
                     base={"n_links": 10}, periods=5, average_periods=2,
                     samples_per_period=20)


SWEEP = f"import sys\nsys.path.insert(0, {str(Path(__file__).resolve().parent)!r})\n" + \
    textwrap.dedent("""
    import json, sys, tempfile, time
    from pathlib import Path
    from hotpaths import sweep_spec
    from snakeocp.sweeps import run_sweep
    spec = sweep_spec(int(sys.argv[1]))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = run_sweep(spec, Path(tmp) / "s.jsonl", workers=1)
        wall = time.perf_counter() - t0
    print(json.dumps({"wall_s": wall, "simulated_s": run.simulated_time,
                      "failed": run.failed, "rate": run.simulated_time / wall}))
""")

FLOQUET = textwrap.dedent("""
    import dataclasses, json, sys, time
    import numpy as np
    from snakeocp.analysis import find_periodic_orbit
    from snakeocp.models import make_model
    from snakeocp.params import paper_params
    from snakeocp.scenarios import paper_scenario
    name = sys.argv[1]
    sc = paper_scenario("fig5", name)
    gait = dataclasses.replace(sc.gait, offset=0.0)
    t0 = time.perf_counter()
    model = make_model(name, paper_params(name))
    find_periodic_orbit(model, gait, sc.controller)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    o = find_periodic_orbit(model, gait, sc.controller)
    second = time.perf_counter() - t0
    print(json.dumps({"first_s": first, "second_s": second,
                      "moduli": sorted(f["modulus"] for f in o.floquet)}))
""")


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _child(code_or_cmd, env: dict, args=(), json_out=True) -> tuple[dict, float]:
    """Run a child process; ``(its JSON line, wall seconds)``."""
    cmd = ([sys.executable, "-c", code_or_cmd, *map(str, args)]
           if isinstance(code_or_cmd, str) else list(code_or_cmd))
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode not in (0, 1) or not res.stdout.strip():
        raise SystemExit(f"{' '.join(cmd[:4])} failed ({res.returncode}): {res.stderr[-2000:]}")
    return (json.loads(res.stdout.strip().splitlines()[-1]) if json_out else {}), wall


def _envs(cache: Path) -> tuple[dict, dict]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("SNAKEOCP_NO_COMPILE", "SNAKEOCP_COMPILE_EAGER")}
    env["SNAKEOCP_CACHE_DIR"] = str(cache)
    return {**env, "SNAKEOCP_NO_COMPILE": "1"}, env


def bench_sweep(cache: Path, n_per_axis: int) -> dict:
    vm_env, co_env = _envs(cache)
    vm, _ = _child(SWEEP, vm_env, [n_per_axis])
    # a cold cache: the first compiled process runs on the VM (an integrator is
    # compiled on its second request), the second compiles the DAE, the third
    # loads it (what a user's later sweeps see)
    cold, _ = _child(SWEEP, co_env, [n_per_axis])
    compiling, _ = _child(SWEEP, co_env, [n_per_axis])
    co, _ = _child(SWEEP, co_env, [n_per_axis])
    out = {"gaits": n_per_axis ** 3, "vm_sim_seconds_per_wall_second": vm["rate"],
           "compiled_sim_seconds_per_wall_second": co["rate"],
           "cold_cache_sim_seconds_per_wall_second": cold["rate"],
           "vm_wall_s": vm["wall_s"], "compiled_wall_s": co["wall_s"],
           "cold_cache_wall_s": cold["wall_s"], "compiling_run_wall_s": compiling["wall_s"],
           "simulated_s": vm["simulated_s"], "failed": [vm["failed"], co["failed"]]}
    out["compiled_over_vm"] = co["rate"] / vm["rate"]
    return out


def bench_floquet(cache: Path) -> dict:
    vm_env, co_env = _envs(cache)
    out = {}
    for name in ("control-oriented", "complex"):
        vm, _ = _child(FLOQUET, vm_env, [name])
        cold, _ = _child(FLOQUET, co_env, [name])
        co, _ = _child(FLOQUET, co_env, [name])
        diff = max(abs(a - b) for a, b in zip(vm["moduli"], co["moduli"]))
        out[name.replace("-", "_")] = {
            "vm_s": vm["second_s"], "compiled_s": co["second_s"],
            "compiled_over_vm": vm["second_s"] / co["second_s"],
            "vm_first_call_s": vm["first_s"], "compiled_first_call_s": co["first_s"],
            "cold_cache_first_call_s": cold["first_s"],
            "max_modulus_difference": diff}
    return out


def _numbers(obj, prefix=""):
    """Every number of a JSON object, by its path (timings left out)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if "time" not in k and "wall" not in k:
                yield from _numbers(v, f"{prefix}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{prefix}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix, float(obj)


def _three_runs(cmd, cache: Path) -> tuple[dict, dict]:
    """VM, cold-cache compiled, warm compiled: ``(timings, {"vm": json, "compiled": json})``."""
    vm_env, co_env = _envs(cache)
    vm, t_vm = _child(cmd, vm_env)
    _, t_cold = _child(cmd, co_env)
    co, t_co = _child(cmd, co_env)
    return ({"vm_s": t_vm, "cold_cache_s": t_cold, "compiled_s": t_co,
             "compiled_over_vm": t_vm / t_co, "cold_cache_extra_s": t_cold - t_vm},
            {"vm": vm, "compiled": co})


def bench_calibrate(cache: Path, quick: bool = False) -> dict:
    """The default calibration (the gait schedule), compiled against ``--no-compile``.

    Args:
        cache: the cache folder of the compiled processes.
        quick: a small training and held-out design.
    """
    out_file = cache.parent / "fitted.toml"
    cmd = [sys.executable, "-m", "snakeocp", "calibrate", "--json", "--no-progress",
           "--out", str(out_file), "--overwrite"]
    if quick:
        cmd += ["--train-sobol", "1", "--heldout-interior", "0"]
    out, runs = _three_runs(cmd, cache)
    a, b = dict(_numbers(runs["vm"])), dict(_numbers(runs["compiled"]))
    out["numbers_compared"] = len(a)
    out["same_keys"] = set(a) == set(b)
    out["max_number_difference"] = max((abs(a[k] - b[k]) for k in a if k in b), default=0.0)
    return out


def bench_calibrate_constant(cache: Path, gait_set: str) -> dict:
    """The constant fit (``--constant``), compiled against ``--no-compile``.

    Args:
        cache: the cache folder of the compiled processes.
        gait_set: the gait set to generate and fit.
    """
    cmd = [sys.executable, "-m", "snakeocp", "calibrate", "--constant", "--gait-set",
           gait_set, "--json", "--no-progress"]
    out, runs = _three_runs(cmd, cache)
    a, b = runs["vm"]["coefficients"], runs["compiled"]["coefficients"]
    out["max_coefficient_rel_difference"] = max(abs(a[k] - b[k]) / abs(a[k]) for k in a)
    return out


def run(quick: bool = False, calibrate: bool = True) -> dict:
    """Every hot path, compiled against ``--no-compile``.

    Args:
        quick: 27-gait sweep and small calibration designs.
        calibrate: include the calibration (minutes).
    """
    result = {"load_average": list(os.getloadavg())}
    with tempfile.TemporaryDirectory(prefix="snakeocp-hotpaths-") as tmp:
        cache = Path(tmp) / "cache"
        result["floquet"] = bench_floquet(cache)
        for k, v in result["floquet"].items():
            say(f"Floquet {k}: VM {v['vm_s']:.2f} s, compiled {v['compiled_s']:.2f} s "
                f"({v['compiled_over_vm']:.2f}x), moduli within {v['max_modulus_difference']:.1e}")
        result["sweep"] = bench_sweep(cache, 3 if quick else 10)
        s = result["sweep"]
        say(f"sweep of {s['gaits']} gaits, one worker: VM "
            f"{s['vm_sim_seconds_per_wall_second']:.0f}, compiled "
            f"{s['compiled_sim_seconds_per_wall_second']:.0f} sim s per wall s "
            f"({s['compiled_over_vm']:.2f}x); cold cache {s['cold_cache_wall_s']:.1f} s, "
            f"compiling run {s['compiling_run_wall_s']:.1f} s, against {s['vm_wall_s']:.1f} s")
        if calibrate:
            result["calibrate"] = bench_calibrate(cache, quick)
            result["calibrate_constant"] = bench_calibrate_constant(
                cache, "small" if quick else "default")
            for key, what in (("calibrate", "calibrate (gait schedule, the default)"),
                              ("calibrate_constant", "calibrate --constant")):
                c = result[key]
                say(f"{what}: VM {c['vm_s']:.1f} s, compiled {c['compiled_s']:.1f} s "
                    f"({c['compiled_over_vm']:.2f}x), cold cache {c['cold_cache_s']:.1f} s")
    result["load_average_end"] = list(os.getloadavg())
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="27-gait sweep, small calibration designs")
    ap.add_argument("--no-calibrate", action="store_true", help="skip the calibration")
    args = ap.parse_args(argv)
    sys.stdout.write(json.dumps(run(args.quick, not args.no_calibrate)) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
