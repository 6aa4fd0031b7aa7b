"""Compiled models (snakeocp.compiled) against the CasADi VM and the numpy baseline.

    python benchmarks/compiled.py            # ~3-6 min on 2 cores; one JSON object on stdout
    python benchmarks/compiled.py --quick    # fewer repeats

Every ratio is of two timings taken in this run, on this machine. The cache is a
fresh temporary folder, so the first use of each entry is a cold build (its
time is reported) and later uses load it.

* ``*_fig5_inprocess``: ``simulate`` of Fig. 5 in one process (states and
  actuator values on the 4001 samples), VM, compiled, and compiled with CVODES,
  with the model and integrators already built/loaded, each at the loosest
  tolerance of TOLERANCE_LADDER (three per decade) where snakeocp is at least as
  accurate as the baseline (RK45 at 1e-6) against IDAS at 1e-11;
  ``*_fig5_speedup_equal_accuracy`` is baseline time / ``simulate`` time with the
  compiled DOP853 integrator (``solver="dop853"``, named in
  ``*_fig5_equal_accuracy_solver``; wall, ``_cpu``: CPU times), ``..._idas``,
  ``..._cvodes``, ``..._dop853`` the same with each compiled solver.
* ``startup``: whole processes (the first run stores the graphs and compiles
  DOP853's library; IDAS's first run is on the VM, its second compiles the DAE,
  later runs load it), as a user runs them (bytecode cache on), interleaved so
  that each ratio compares runs under the same load: ``python -c "import numpy,
  casadi"`` (the floor), ``snakeocp simulate --scenario fig5 --model complex
  --json`` with a warm cache (``--solver auto``, the default: DOP853 at its own
  1e-5), the same with ``--t-final 1`` (the command's start-up without the 200 s
  run: ``complex_fig5_startup_over_import_floor``), with ``--solver idas`` (IDAS
  at 1e-8, the default before auto: ``..._whole_process_over_import_floor_idas``)
  and with ``--no-compile``, and the numpy baseline in a fresh process
  (``baseline_fig5.py``, RK45 at the equal-accuracy tolerance 1e-6).
* ``command_startup``: ``snakeocp COMMAND --help`` for every command against the
  floor (what each command imports and parses).
* ``floquet``, ``sweep``: compiled against ``--no-compile`` for the monodromy
  of the paper gait and a small complex-model sweep on one worker.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import baseline_numpy as bn  # noqa: E402

from snakeocp import compiled  # noqa: E402
from snakeocp.gaits import amplitude_profile  # noqa: E402
from snakeocp.models import make_model  # noqa: E402
from snakeocp.params import paper_params  # noqa: E402
from snakeocp.scenarios import paper_scenario  # noqa: E402
from snakeocp.simulate import simulate  # noqa: E402


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _rhs_kwargs(name, params, gait, ctrl) -> dict:
    common = dict(alpha=gait.amplitude, omega=gait.frequency, beta=gait.phase_shift,
                  kp=ctrl.kp, kd=ctrl.kd, weights=amplitude_profile(gait.pattern, params.n_links))
    if name == "complex":
        coeffs = dict(n_links=params.n_links, mass=params.mass, half_length=params.half_length,
                      inertia=params.inertia)
    else:
        coeffs = dict(n_links=params.n_links, mass=params.mass,
                      link_length=params.link_length)
    coeffs.update(c_t=params.c_t, c_n=params.c_n, mu_n=params.mu_n, lambda_1=params.lambda_1,
                  lambda_2=params.lambda_2, lambda_3=params.lambda_3)
    return {**coeffs, **{k: (v.tolist() if isinstance(v, np.ndarray) else v)
                         for k, v in common.items()}}


def _timed(fn, repeats):
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), out


def _timed_cpu(fn, repeats):
    """``(median wall, median CPU, result)`` of ``repeats`` calls of ``fn``."""
    walls, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), out


#: tolerances tried, loosest first, until snakeocp is as accurate as the baseline:
#: three per decade (1, 0.5, 0.2) so that the figure is not charged up to 10x too tight;
#: from 1e-4, since DOP853 is as accurate as the baseline at 1e-5 (IDAS needs 1e-9)
TOLERANCE_LADDER = tuple(m * 10.0 ** -e for e in range(4, 12) for m in (1.0, 0.5, 0.2))

#: the in-process runs: (key, solver, compiled); the headline ratio is DOP853's
SOLVER_MODES = (("vm", "idas", False), ("compiled", "idas", True),
                ("compiled_cvodes", "cvodes", True), ("compiled_dop853", "dop853", True))
HEADLINE_MODE = "compiled_dop853"


def _equal_accuracy(m, sc, timepts, ref, err_base, solver: str):
    """The loosest tolerance of TOLERANCE_LADDER at which ``simulate`` with ``solver``
    ends at most ``err_base`` from ``ref``: ``(tol, error)``."""
    for tol_k in TOLERANCE_LADDER:
        tr = simulate(m, sc.gait, sc.controller, timepts=timepts, rtol=tol_k, atol=tol_k,
                      solver=solver)
        err = float(np.max(np.abs(tr.cm_position[-1] - ref)))
        if err <= err_base:
            return tol_k, err
    return tol_k, err


def bench_inprocess(name: str, repeats: int, tol: float = 1e-6) -> dict:
    """Fig. 5 in one process: the baseline, then snakeocp (states and the actuator
    values on the 4001 samples) on the VM and compiled, IDAS (the default) and
    CVODES, each at the loosest tolerance that is as accurate as the baseline."""
    params = paper_params(name)
    sc = paper_scenario("fig5", name)
    timepts = sc.timepts()
    compiled.set_enabled(False)
    model = make_model(name, params)
    ref_run = simulate(model, sc.gait, sc.controller, solver="idas",
                       timepts=timepts, rtol=1e-11, atol=1e-11)
    ref = ref_run.cm_position[-1]
    cls = bn.ComplexRHS if name == "complex" else bn.ControlOrientedRHS
    rhs = cls(**_rhs_kwargs(name, params, sc.gait, sc.controller))
    segments = sc.gait.offset.segments(0.0, sc.t_final)
    c0, t0 = time.process_time(), time.perf_counter()
    _, xb, _ = bn.simulate_baseline(rhs, segments, timepts, np.zeros(model.n_x), tol, tol)
    t_base, c_base = time.perf_counter() - t0, time.process_time() - c0
    nq = model.n_q
    err_base = float(np.max(np.abs(xb[-1, nq - 2:nq] - ref)))
    out = {"model": name, "baseline_integration_s": t_base, "baseline_integration_cpu_s": c_base,
           "baseline_error_m": err_base, "load_average": list(os.getloadavg()),
           # the equal-accuracy test is on the final position; this is every state at
           # every sample, against the same reference (what a plot of the run shows)
           "baseline_error_all_samples": float(np.max(np.abs(xb - ref_run.x)))}
    for mode, solver, on in SOLVER_MODES:
        compiled.set_enabled(on)
        t0 = time.perf_counter()
        m = make_model(name, params)
        simulate(m, sc.gait, sc.controller, timepts=timepts, rtol=tol, atol=tol, solver=solver)
        out[f"{mode}_first_run_s"] = time.perf_counter() - t0
        tol_k, err = _equal_accuracy(m, sc, timepts, ref, err_base, solver)
        wall, cpu, tr = _timed_cpu(lambda: simulate(m, sc.gait, sc.controller, timepts=timepts,
                                                    rtol=tol_k, atol=tol_k, solver=solver),
                                   repeats)
        out[mode] = {"solver": solver, "tol": tol_k, "error_m": err, "wall_s": wall,
                     "cpu_s": cpu, "final_position": tr.cm_position[-1].tolist(),
                     "error_all_samples": float(np.max(np.abs(tr.x - ref_run.x)))}
    compiled.set_enabled(None)
    out["load_average_end"] = list(os.getloadavg())
    head = out[HEADLINE_MODE]
    out["equal_accuracy_solver"] = head["solver"]
    out["speedup_equal_accuracy"] = t_base / head["wall_s"]
    out["speedup_equal_accuracy_cpu"] = c_base / head["cpu_s"]
    for mode, suffix in (("vm", "vm"), ("compiled", "idas"), ("compiled_cvodes", "cvodes"),
                         ("compiled_dop853", "dop853")):
        out[f"speedup_equal_accuracy_{suffix}"] = t_base / out[mode]["wall_s"]
        out[f"speedup_equal_accuracy_{suffix}_cpu"] = c_base / out[mode]["cpu_s"]
    out["compiled_over_vm"] = out["vm"]["wall_s"] / out["compiled"]["wall_s"]
    out["same_result_as_vm"] = (out["vm"]["tol"] == out["compiled"]["tol"]
                                and out["vm"]["final_position"]
                                == out["compiled"]["final_position"])
    return out


def _run_process(cmd, env) -> tuple[float, float, str]:
    """``(wall, CPU of the child (user + sys), stdout)`` of one run of ``cmd``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {err[-500:]}")
    return wall, _child_cpu(), out


_CPU_SEEN = [0.0]


def _child_cpu() -> float:
    """CPU seconds of the children reaped since the last call."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    total = ru.ru_utime + ru.ru_stime
    delta, _CPU_SEEN[0] = total - _CPU_SEEN[0], total
    return delta


def _process(cmd, env, repeats):
    walls, outs = [], []
    for _ in range(repeats):
        wall, _, out = _run_process(cmd, env)
        walls.append(wall)
        outs.append(out)
    return statistics.median(walls), outs[-1]


def _interleaved(cmds: dict, env, repeats: int) -> dict:
    """Each command of ``cmds`` run ``repeats`` times in turn (so that every ratio
    compares runs under the same load): ``{name: (median wall, median CPU, stdout)}``."""
    rows = {k: ([], [], "") for k in cmds}
    for _ in range(repeats):
        for k, cmd in cmds.items():
            wall, cpu, out = _run_process(cmd, env)
            rows[k][0].append(wall)
            rows[k][1].append(cpu)
            rows[k] = (rows[k][0], rows[k][1], out)
    return {k: (statistics.median(w), statistics.median(c), o) for k, (w, c, o) in rows.items()}


def user_environment(cache: Path) -> dict:
    """The environment of a user's run: compilation on (deferred as by default), the
    given cache folder, and Python's bytecode cache on (an installed package has its
    ``.pyc`` files; ``PYTHONDONTWRITEBYTECODE`` would charge each run with compiling
    snakeocp's sources, 35 ms)."""
    env = {**os.environ, "SNAKEOCP_CACHE_DIR": str(cache)}
    for name in ("SNAKEOCP_NO_COMPILE", "SNAKEOCP_COMPILE_EAGER", "PYTHONDONTWRITEBYTECODE"):
        env.pop(name, None)
    return env


def bench_command_startup(repeats: int, env: dict) -> dict:
    """``snakeocp COMMAND --help`` per command (its imports and parser) against the floor
    ``python -c "import numpy, casadi"``, interleaved: ``{command: seconds}`` and the
    ratio of each to the floor."""
    from snakeocp.cli import COMMANDS

    py = sys.executable
    cmds = {"floor": [py, "-c", "import numpy, casadi"]}
    cmds.update({c: [py, "-m", "snakeocp", c, "--help"] for c in COMMANDS})
    _run_process(cmds["simulate"], env)          # bytecode written
    rows = _interleaved(cmds, env, repeats)
    floor = rows["floor"][0]
    return {"wall_s": {k: v[0] for k, v in rows.items()},
            "cpu_s": {k: v[1] for k, v in rows.items()},
            "over_import_floor": {k: v[0] / floor for k, v in rows.items() if k != "floor"}}


def bench_startup(repeats: int, cache: Path) -> dict:
    """Whole processes of the Fig. 5 command against the import floor, interleaved
    (see the module docstring): the command as a user types it (``--solver auto``,
    the default: DOP853 at its own 1e-5 where compiled code runs), its start-up
    (``--t-final 1``), IDAS at 1e-8 (``--solver idas``, the default until auto) and
    ``--no-compile`` (IDAS on the VM)."""
    env = user_environment(cache)
    py = sys.executable
    sim_cmd = [py, "-m", "snakeocp", "simulate", "--scenario", "fig5", "--model", "complex",
               "--json"]
    idas_cmd = sim_cmd + ["--solver", "idas"]
    _child_cpu()
    cold, _, _ = _run_process(sim_cmd, env)     # first run: graphs stored, DOP853 compiled
    _run_process(idas_cmd, env)                 # IDAS's first run: VM integrators
    compiling, _, _ = _run_process(idas_cmd, env)  # second run: the DAE is compiled
    rows = _interleaved({"floor": [py, "-c", "import numpy, casadi"], "warm": sim_cmd,
                         "start_up": sim_cmd + ["--t-final", "1"], "idas": idas_cmd,
                         "no_compile": sim_cmd + ["--no-compile"]}, env, repeats)
    (floor, floor_cpu, _), (warm, warm_cpu, out_warm) = rows["floor"], rows["warm"]
    (up, up_cpu, _), (idas, idas_cpu, out_idas) = rows["start_up"], rows["idas"]
    vm, vm_cpu, out_vm = rows["no_compile"]
    params, sc = paper_params("complex"), paper_scenario("fig5", "complex")
    cfg = {"model": "complex", "rhs": _rhs_kwargs("complex", params, sc.gait, sc.controller),
           "segments": [list(s) for s in sc.gait.offset.segments(0.0, sc.t_final)],
           "timepts": sc.timepts().tolist(), "n_x": 2 * (params.n_links + 2), "tol": 1e-6}
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
        json.dump(cfg, fh)
    try:
        base, _ = _process([py, str(HERE / "baseline_fig5.py"), fh.name], env, 1)
    finally:
        os.unlink(fh.name)
    warm_json, vm_json = json.loads(out_warm), json.loads(out_vm)
    same = json.loads(out_idas)["final_position"] == vm_json["final_position"]
    return {"import_floor_s": floor, "cold_cache_s": cold, "compiling_run_s": compiling,
            "warm_cache_s": warm, "start_up_s": up, "idas_s": idas, "no_compile_s": vm,
            "baseline_process_s": base, "warm_integrator": warm_json["integrator"],
            "import_floor_cpu_s": floor_cpu, "warm_cache_cpu_s": warm_cpu,
            "start_up_cpu_s": up_cpu, "idas_cpu_s": idas_cpu,
            "no_compile_cpu_s": vm_cpu, "load_average": list(os.getloadavg()),
            "compile_cost_s": compiling - vm, "same_result_as_no_compile": same,
            "warm_final_position": warm_json["final_position"],
            "warm_minus_no_compile_m": float(np.linalg.norm(
                np.subtract(warm_json["final_position"], vm_json["final_position"]))),
            "complex_fig5_whole_process_over_import_floor": warm / floor,
            "complex_fig5_whole_process_over_import_floor_cpu": warm_cpu / floor_cpu,
            "complex_fig5_startup_over_import_floor": up / floor,
            "complex_fig5_startup_over_import_floor_cpu": up_cpu / floor_cpu,
            "complex_fig5_whole_process_over_import_floor_idas": idas / floor,
            "complex_fig5_whole_process_over_import_floor_idas_cpu": idas_cpu / floor_cpu,
            "complex_fig5_whole_process_speedup": base / warm,
            "complex_fig5_whole_process_speedup_idas": base / idas,
            "complex_fig5_whole_process_speedup_no_compile": base / vm}


def bench_floquet(repeats: int) -> dict:
    from snakeocp.analysis import find_periodic_orbit

    sc = paper_scenario("fig5", "control-oriented")
    gait = dataclasses.replace(sc.gait, offset=0.0)
    out = {}
    for mode in ("vm", "compiled"):
        compiled.set_enabled(mode == "compiled")
        model = make_model("control-oriented", paper_params("control-oriented"))
        find_periodic_orbit(model, gait, sc.controller)
        out[f"{mode}_s"], _ = _timed(lambda: find_periodic_orbit(model, gait, sc.controller),
                                     repeats)
    compiled.set_enabled(None)
    out["compiled_over_vm"] = out["vm_s"] / out["compiled_s"]
    return out


def bench_sweep(n_per_axis: int) -> dict:
    from snakeocp.sweeps import SweepSpec, run_sweep

    spec = SweepSpec(model="complex",
                     grid={"alpha": np.radians(np.linspace(5, 40, n_per_axis)).tolist(),
                           "omega": np.radians(np.linspace(60, 180, n_per_axis)).tolist(),
                           "beta": np.radians(np.linspace(10, 80, n_per_axis)).tolist()},
                     base={"n_links": 10}, periods=5, average_periods=2, samples_per_period=20)
    out = {"gaits": spec.n_points}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("vm", "compiled"):
            compiled.set_enabled(mode == "compiled")
            # one point first, so the compiled side is timed with its cache warm
            one = dataclasses.replace(spec, grid={k: v[:1] for k, v in spec.grid.items()})
            run_sweep(one, Path(tmp) / f"warm_{mode}.jsonl", workers=1)
            t0 = time.perf_counter()
            run = run_sweep(spec, Path(tmp) / f"{mode}.jsonl", workers=1)
            wall = time.perf_counter() - t0
            out[f"{mode}_sim_seconds_per_wall_second"] = run.simulated_time / wall
    compiled.set_enabled(None)
    out["compiled_over_vm"] = (out["compiled_sim_seconds_per_wall_second"]
                               / out["vm_sim_seconds_per_wall_second"])
    return out


#: the whole-process figures of :func:`bench_startup` copied to the top level
STARTUP_KEYS = ("complex_fig5_whole_process_over_import_floor",
                "complex_fig5_whole_process_over_import_floor_cpu",
                "complex_fig5_startup_over_import_floor",
                "complex_fig5_startup_over_import_floor_cpu",
                "complex_fig5_whole_process_over_import_floor_idas",
                "complex_fig5_whole_process_over_import_floor_idas_cpu",
                "complex_fig5_whole_process_speedup",
                "complex_fig5_whole_process_speedup_idas")


def run_fig5_and_startup(repeats: int, cache: Path) -> dict:
    """The Fig. 5 equal-accuracy ratios in process (both models) and the whole-process
    and per-command start-up figures, with the cache in ``cache``: a dict whose
    top-level keys ``*_fig5_speedup_equal_accuracy``,
    ``complex_fig5_whole_process_over_import_floor`` and
    ``complex_fig5_whole_process_speedup`` are the issue's figures (also used by
    ``benchmarks/run.py``).

    Args:
        repeats: timed repeats (medians); whole processes run at least 3 times.
        cache: an empty folder for the cache (in process: compiled on first use).
    """
    result = {}
    saved = {k: os.environ.get(k) for k in ("SNAKEOCP_CACHE_DIR", "SNAKEOCP_COMPILE_EAGER")}
    os.environ["SNAKEOCP_CACHE_DIR"] = str(cache)
    os.environ["SNAKEOCP_COMPILE_EAGER"] = "1"   # in process: compile on first use
    try:
        for name in ("complex", "control-oriented"):
            r = bench_inprocess(name, repeats)
            key = name.replace("-", "_")
            result[f"{key}_fig5_inprocess"] = r
            result[f"{key}_fig5_speedup_equal_accuracy"] = r["speedup_equal_accuracy"]
            for solver in ("idas", "cvodes", "dop853"):
                result[f"{key}_fig5_speedup_equal_accuracy_{solver}"] = \
                    r[f"speedup_equal_accuracy_{solver}"]
            result[f"{key}_fig5_speedup_equal_accuracy_cpu"] = r["speedup_equal_accuracy_cpu"]
            result[f"{key}_fig5_equal_accuracy_solver"] = r["equal_accuracy_solver"]
            say(f"{name} Fig. 5 in process at equal accuracy (baseline error "
                f"{r['baseline_error_m']:.2e} m): baseline {r['baseline_integration_s']:.2f} s; "
                f"VM {r['vm']['wall_s']:.3f} s at {r['vm']['tol']:g} "
                f"({r['speedup_equal_accuracy_vm']:.1f}x); compiled IDAS "
                f"{r['compiled']['wall_s']:.3f} s at {r['compiled']['tol']:g} "
                f"({r['speedup_equal_accuracy_idas']:.1f}x, CPU "
                f"{r['speedup_equal_accuracy_idas_cpu']:.1f}x); compiled CVODES "
                f"{r['compiled_cvodes']['wall_s']:.3f} s at {r['compiled_cvodes']['tol']:g} "
                f"({r['speedup_equal_accuracy_cvodes']:.1f}x); DOP853 in C "
                f"{r['compiled_dop853']['wall_s']:.3f} s at {r['compiled_dop853']['tol']:g} "
                f"({r['speedup_equal_accuracy_dop853']:.1f}x, CPU "
                f"{r['speedup_equal_accuracy_dop853_cpu']:.1f}x); same result as the VM: "
                f"{r['same_result_as_vm']}; load {r['load_average'][0]:.1f}")
        s = bench_startup(max(repeats, 3), cache / "startup")
        result["startup"] = s
        for k in STARTUP_KEYS:
            result[k] = s[k]
        say(f"whole process: floor {s['import_floor_s']:.3f} s, warm cache "
            f"{s['warm_cache_s']:.3f} s ({s['complex_fig5_whole_process_speedup']:.1f}x faster "
            f"than the numpy process {s['baseline_process_s']:.1f} s), no-compile "
            f"{s['no_compile_s']:.3f} s, first run {s['cold_cache_s']:.1f} s, compiling run "
            f"{s['compiling_run_s']:.1f} s; warm / floor "
            f"{s['complex_fig5_whole_process_over_import_floor']:.2f} (CPU "
            f"{s['complex_fig5_whole_process_over_import_floor_cpu']:.2f}); start-up "
            f"(--t-final 1) / floor {s['complex_fig5_startup_over_import_floor']:.2f} (CPU "
            f"{s['complex_fig5_startup_over_import_floor_cpu']:.2f}); the default ran "
            f"{s['warm_integrator']}; --solver idas / floor "
            f"{s['complex_fig5_whole_process_over_import_floor_idas']:.2f} (CPU "
            f"{s['complex_fig5_whole_process_over_import_floor_idas_cpu']:.2f}); load "
            f"{s['load_average'][0]:.1f}")
        c = bench_command_startup(max(repeats, 3), user_environment(cache / "startup"))
        result["command_startup"] = c
        say("start-up per command (--help) over the import floor: " + ", ".join(
            f"{k} {v:.2f}" for k, v in c["over_import_floor"].items()))
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, 27-gait sweep")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else 3
    result = {"machine": {"cpus": os.cpu_count(), "load_average": list(os.getloadavg())}}
    with tempfile.TemporaryDirectory(prefix="snakeocp-bench-cache-") as cache:
        result.update(run_fig5_and_startup(repeats, Path(cache)))
        os.environ["SNAKEOCP_CACHE_DIR"] = cache
        os.environ["SNAKEOCP_COMPILE_EAGER"] = "1"
        result["floquet"] = bench_floquet(repeats)
        result["sweep"] = bench_sweep(3 if args.quick else 5)
        say(f"Floquet (control-oriented) compiled/VM {result['floquet']['compiled_over_vm']:.2f}x; "
            f"sweep ({result['sweep']['gaits']} gaits, complex) compiled/VM "
            f"{result['sweep']['compiled_over_vm']:.2f}x")
    result["machine"]["load_average_end"] = list(os.getloadavg())
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
