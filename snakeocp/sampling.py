"""The actuator values and outputs of a simulation at its samples, block by block.

A run's samples come a segment at a time (:mod:`snakeocp.simulate` splits the
horizon at the offset switches), and the actuator values (the PD law through the
model's computed torque) and the model's outputs at them are evaluated sample by
sample (compiled C, mapped over the samples; 15 ms for Fig. 5's 4001 samples of
the complex model). :class:`SampleValues` takes each segment's block as it comes:
where the next segment then integrates outside the interpreter (the compiled
DOP853 releases Python's lock while it runs) and a core is free
(:func:`core_free`), the block is evaluated in a background thread meanwhile, so
the machine does both at once. The thread runs only while the main thread is inside
that compiled run (:meth:`SampleValues.beside`), so the two threads never use
CasADi at the same time whatever CasADi does with Python's lock (3.8.2 holds it in
numeric calls: two threads calling two Functions take as long as one thread calling
both; a build that releases it would otherwise let CasADi objects be used from two
threads at once, which they are not made for).
The values are the same, bit for bit, as one evaluation of every sample (each
sample is evaluated on its own), and the same work is done either way.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from .batch import batch_function
from .closedloop import closed_loop_functions, gait_parameter_matrix
from .gaits import Gait, JointPD
from .models.base import Model

__all__ = ["SampleValues", "values_at", "core_free", "BACKGROUND_MIN_SAMPLES"]

#: the smallest block evaluated in the background (a thread costs about 0.1 ms)
BACKGROUND_MIN_SAMPLES = 64


def core_free() -> bool:
    """Whether this process likely has a core to itself beside its own: the 1-minute
    load average at most the process's CPUs less one half. A background thread pays
    only there (Fig. 5 complex on a free core: 15 ms less wall); on a machine whose
    cores are all busy it cost 6 ms more CPU and 9 ms more wall (threads sharing one
    core's caches), so there the blocks are evaluated at the end."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return False
    return cpus > 1 and load <= cpus - 0.5


def values_at(model: Model, gait: Gait, controller: JointPD, p, t, x) -> tuple:
    """``(u, outputs)`` at the samples ``t`` (K,), ``x`` (K, n_x): the actuator
    values (K, n_u) and :meth:`Model.evaluate_outputs` (a dict by output name).

    The closed loop is built only when the actuator's compiled library is not found
    by the stored graph's identity (or compiled code cannot run).

    Args:
        model: the model.
        gait: the gait (its offset schedule gives each sample's offset).
        controller: the joint PD.
        p: the coefficient vector.
        t: sample times [s].
        x: the states at them.
    """
    known = model.graph_identity(f"closed_loop {controller.kind} u")
    u_fn = (lambda: closed_loop_functions(model, controller.kind)["u"])
    u_batch = model.cached(("u_batch", controller.kind), lambda: batch_function(
        u_fn if known is not None else u_fn(), known_as=known, name="actuator"))
    G = gait_parameter_matrix(gait, controller, model.n_links, t)
    u = u_batch(t[None, :], x.T, G, p, k=t.size)[0].T
    return u, model.evaluate_outputs(x, u, p)


class SampleValues:
    """:func:`values_at` of a run's samples, given block by block (:meth:`add`) and
    read once at the end (:meth:`values`).

    Args:
        model, gait, controller, p: as for :func:`values_at`.
    """

    def __init__(self, model: Model, gait: Gait, controller: JointPD, p):
        self._args = (model, gait, controller, p)
        self._blocks: list[list] = []           # [t, x, (u, outputs) | exception | None]
        self._thread: threading.Thread | None = None
        self._deferred: list | None = None      # the block the next beside() evaluates
        self.background = core_free()           # asked once per run

    def add(self, t: np.ndarray, x: np.ndarray, *, background: bool = False) -> None:
        """The next block of samples.

        Args:
            t: its times (k,).
            x: its states (k, n_x).
            background: evaluate it in a background thread during the next
                :meth:`beside` (for a block followed by a compiled run that releases
                Python's lock) where a core is free (:func:`core_free`, asked when
                the run starts), else when :meth:`values` asks.
        """
        self._join()
        block = [t, x, None]
        self._blocks.append(block)
        self._deferred = None
        if background and self.background and t.size >= BACKGROUND_MIN_SAMPLES:
            self._deferred = block

    def beside(self, run):
        """``run()``, with the block last added for the background (:meth:`add`)
        evaluated in a thread meanwhile; the thread is joined before this returns, so
        it lives only while ``run`` does. ``run`` must make no CasADi call (the
        compiled DOP853's C, whose call releases Python's lock).

        Args:
            run: a callable of no arguments; its result is returned.
        """
        block, self._deferred = self._deferred, None
        if block is not None:
            self._thread = threading.Thread(target=self._evaluate, args=(block,),
                                            name="snakeocp-samples", daemon=True)
            self._thread.start()
        try:
            return run()
        finally:
            self._join()

    def _evaluate(self, block: list) -> None:
        try:
            block[2] = values_at(*self._args, block[0], block[1])
        except BaseException as err:            # raised again by values()
            block[2] = err

    def _join(self) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def values(self, t: np.ndarray, x: np.ndarray) -> tuple:
        """``(u, outputs)`` at ``t``, ``x``: from the first blocks added, whose samples
        joined are ``t`` (those not evaluated yet in one evaluation now), else one
        evaluation of ``t``, ``x``.

        Args:
            t: the run's sample times.
            x: its states.
        """
        self._join()
        blocks, n = [], 0
        for block in self._blocks:
            if n >= t.size:
                break
            if block[0].size:
                blocks.append(block)
                n += block[0].size
        if (n != t.size or not blocks
                or not np.array_equal(np.concatenate([b[0] for b in blocks]), t)):
            return values_at(*self._args, t, x)
        for block in blocks:
            if isinstance(block[2], BaseException):
                raise block[2]
        pending = [b for b in blocks if b[2] is None]
        if pending:                                 # evaluated together, then split
            u, out = values_at(*self._args, np.concatenate([b[0] for b in pending]),
                               np.concatenate([b[1] for b in pending]))
            at = np.cumsum([b[0].size for b in pending])[:-1]
            for i, block in enumerate(pending):
                block[2] = (np.split(u, at)[i], {k: np.split(v, at)[i] for k, v in out.items()})
        u = np.concatenate([b[2][0] for b in blocks])
        outputs = {k: np.concatenate([b[2][1][k] for b in blocks]) for k in blocks[0][2][1]}
        return u, outputs
