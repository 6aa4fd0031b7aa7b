"""The benchmark's numpy baseline is a second, independent derivation of both closed
loops: Newton-Euler with the joint constraint forces as unknowns (complex model)
and eq. (40) in its explicit printed form (control-oriented model). It must agree
with snakeocp's CasADi closed loop at random states and times."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _load_run():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("bench_run", BENCH / "run.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(BENCH))


@pytest.mark.parametrize("model", ["complex", "control-oriented"])
def test_numpy_baseline_matches_the_casadi_closed_loop(model):
    run = _load_run()
    assert run.check_baseline(model, n_states=40, seed=3) < 1e-9


@pytest.mark.slow
def test_benchmark_quick_run_ends_with_one_json_object():
    proc = subprocess.run([sys.executable, str(BENCH / "run.py"), "--quick"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    res = json.loads(lines[0])
    for key in ("complex_fig5_speedup", "control_oriented_fig5_speedup",
                "sweep_sim_seconds_per_wall_second", "complex_fig5_speedup_equal_accuracy",
                "control_oriented_fig5_speedup_equal_accuracy",
                "complex_fig5_whole_process_over_import_floor",
                "complex_fig5_whole_process_speedup", "command_startup_over_import_floor"):
        assert key in res
    assert res["compiled"]["complex_fig5_inprocess"]["same_result_as_vm"]
    assert res["complex_fig5"]["final_position_difference_m"] < 1e-3
    assert res["control_oriented_fig5"]["final_position_difference_m"] < 1e-3
