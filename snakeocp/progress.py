"""Reports of a solver's iterations while it runs, for a person watching.

A long IPOPT solve (a gait optimisation, a calibration) is minutes of silence
unless something reports its iterations. :func:`iteration_progress` sets, for
the code inside its block (this thread and context only), a callable that
every IPOPT solve of the package (:func:`snakeocp.nlp.solve_nlp`) calls after
each iteration with ``(iteration, objective, constraint_violation)``;
:func:`report_iteration` is what the solver's iteration callback calls. Outside
such a block nothing is reported and nothing is printed::

    with iteration_progress(lambda k, f, v: print(k, f, v, file=sys.stderr)):
        sol = solve_gait(problem)

:func:`partial_results` likewise collects, for a hard stop on Ctrl-C
(:mod:`snakeocp.cli._interrupt`), a way to build the result of the iterate a
running solve has kept so far: a solve calls :func:`offer_partial` with it.
"""

from __future__ import annotations

import contextlib
import contextvars
from typing import Callable

__all__ = ["iteration_progress", "offer_partial", "partial_results", "report_iteration"]

_REPORT: contextvars.ContextVar = contextvars.ContextVar("snakeocp_iteration_report",
                                                         default=None)
_PARTIAL: contextvars.ContextVar = contextvars.ContextVar("snakeocp_partial_result",
                                                          default=None)


@contextlib.contextmanager
def iteration_progress(report: Callable[[int, float, float], None] | None):
    """Report every solver iteration inside the block to ``report``.

    Args:
        report: called as ``report(iteration, objective, constraint_violation)``;
            None reports nothing.
    """
    token = _REPORT.set(report)
    try:
        yield
    finally:
        _REPORT.reset(token)


def report_iteration(iteration: int, objective: float, violation: float) -> None:
    """Pass one iteration to the reporter of :func:`iteration_progress`, if any.

    Args:
        iteration: the iteration number (0: the start).
        objective: the objective at the iterate.
        violation: its largest constraint violation.
    """
    report = _REPORT.get()
    if report is not None:
        report(int(iteration), float(objective), float(violation))


@contextlib.contextmanager
def partial_results(sink: Callable[[Callable[[], object]], None] | None):
    """Pass every partial-result builder a solve inside the block offers to ``sink``.

    Args:
        sink: called as ``sink(make)`` when a solve starts, ``make()`` building the
            result of the iterate that solve has kept so far (from any thread: the
            iterates are replaced whole, never changed in place); None collects nothing.
    """
    token = _PARTIAL.set(sink)
    try:
        yield
    finally:
        _PARTIAL.reset(token)


def offer_partial(make: Callable[[], object]) -> None:
    """Pass ``make`` to the sink of :func:`partial_results`, if any.

    Args:
        make: builds the result of the iterate kept so far (no arguments).
    """
    sink = _PARTIAL.get()
    if sink is not None:
        sink(make)
