"""The samples' actuator values and outputs evaluated block by block, in a background
thread while the next DOP853 segment runs (snakeocp.sampling)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from snakeocp import compiled, sampling
from snakeocp.gaits import Gait, JointPD, OffsetSchedule
from snakeocp.models import make_model
from snakeocp.params import paper_params
from snakeocp.simulate import simulate

GAIT = Gait("lateral", 0.3, 2.0, 0.5, OffsetSchedule(((1.0, 2.0, 0.05),)))
T = np.linspace(0.0, 3.0, 301)                  # segments of 100 samples each


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")
def test_blocks_evaluated_in_the_background_give_the_same_trajectory(compiling,
                                                                     monkeypatch):
    """With a core free the segments' samples (100 each) are evaluated in background
    threads while the next segment integrates, the last one and the first sample at
    the end; the trajectory is the serial evaluation's bit for bit. A background
    evaluation runs only while the main thread is inside the next segment's compiled
    run (SampleValues.beside), never while it could make a CasADi call itself."""
    model = make_model("complex", paper_params("complex", 3))
    runs, threads, inside = {}, [], []
    evaluate, beside = sampling.values_at, sampling.SampleValues.beside
    running = threading.Event()                 # the main thread is inside beside()

    def spy(*args):
        background = threading.current_thread() is not threading.main_thread()
        threads.append(background)
        if background:
            inside.append(running.is_set())
        out = evaluate(*args)
        if background:
            inside.append(running.is_set())
        return out

    def watched(self, run):
        running.set()
        try:
            return beside(self, run)
        finally:
            running.clear()

    monkeypatch.setattr(sampling, "values_at", spy)
    monkeypatch.setattr(sampling.SampleValues, "beside", watched)
    for free in (False, True):
        monkeypatch.setattr(sampling, "core_free", lambda free=free: free)
        threads.clear()
        runs[free] = simulate(model, GAIT, JointPD(), timepts=T, solver="dop853")
        assert threads == ([True, True, False] if free else [False]), (free, threads)
    assert inside == [True] * 4, inside
    for name in ("x", "u", "heading", "power", "link_x", "joint_velocities"):
        assert np.array_equal(getattr(runs[True], name), getattr(runs[False], name)), name


def test_a_core_is_free_only_below_the_process_cpus(monkeypatch):
    """core_free: the 1-minute load average at most the CPUs less one half."""
    monkeypatch.setattr(sampling.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    for load, free in ((0.9, True), (1.5, True), (1.6, False), (3.2, False)):
        monkeypatch.setattr(sampling.os, "getloadavg", lambda load=load: (load, 0.0, 0.0))
        assert sampling.core_free() is free, load
    monkeypatch.setattr(sampling.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(sampling.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert sampling.core_free() is False
