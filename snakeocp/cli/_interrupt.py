"""Ctrl-C within a second, even inside a long call into compiled code.

Python runs a SIGINT handler only between bytecodes; a command stuck in one long
C++ call (CasADi building an NLP and its derivatives can take tens of seconds)
would notice Ctrl-C only when that call returns. :func:`hard_stop_on_sigint`
installs a watchdog: the signal's arrival is seen at once through
:func:`signal.set_wakeup_fd`, and if the Python-level handler has not run within
``grace`` seconds (so no code of ours could stop the work and save what it had),
the process says so on stderr and exits with status 130 at once. Results are
written atomically (:mod:`snakeocp.cli._output`), so no truncated file is left
under an asked name. Once the handler has run, the command is stopping normally
(saving its partial result) and the watchdog leaves it alone. The watchdog is a
Python thread, so it acts while the long call has released the GIL, as CasADi's
solvers and function builders do (a pure-Python loop checks signals itself).

Before that exit the watchdog runs the callbacks registered with
:func:`on_hard_stop` (each in its own thread, given :data:`SAVE_BUDGET` seconds,
an exception reported in one line): :func:`save_on_hard_stop` makes one that
writes the result of the iterate a running IPOPT solve has kept so far (offered
through :func:`snakeocp.progress.offer_partial`), so that ``calibrate`` and
``optimise-gait`` keep their best iterate even then. The iterate is read while
the main thread may be inside IPOPT: the recorder replaces its ``(f, x)`` tuples
whole (one attribute store under the GIL) and never changes an array it kept.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

from ..progress import partial_results

__all__ = ["SAVE_BUDGET", "hard_stop_on_sigint", "on_hard_stop", "save_on_hard_stop"]

SAVE_BUDGET = 2.0         # seconds a hard stop gives each registered callback
_HARD_STOP: list = []     # the callbacks of the open on_hard_stop blocks, innermost last
_LOCK = threading.Lock()


@contextlib.contextmanager
def on_hard_stop(callback):
    """Inside the block, a hard stop (:func:`hard_stop_on_sigint`) calls ``callback()``
    before it exits (from the watchdog's thread, the main thread still busy).

    Args:
        callback: no arguments; what it returns is ignored.
    """
    with _LOCK:
        _HARD_STOP.append(callback)
    try:
        yield
    finally:
        with _LOCK:
            _HARD_STOP.remove(callback)


@contextlib.contextmanager
def save_on_hard_stop(write):
    """Inside the block, a hard stop calls ``write(result)`` with the result of the
    iterate the latest IPOPT solve has kept so far (nothing when no solve started).

    Args:
        write: writes a partial result (the problem's own type, built by its solve).
    """
    latest = []

    def save():
        if latest:
            write(latest[-1]())

    with partial_results(latest.append), on_hard_stop(save):
        yield


def _run_hard_stop_callbacks(label: str, budget: float) -> None:
    """Run the registered callbacks, innermost first, each for at most ``budget`` s."""
    with _LOCK:
        callbacks = list(reversed(_HARD_STOP))
    for callback in callbacks:
        errors: list = []

        def call(callback=callback, errors=errors):
            try:
                callback()
            except BaseException as err:   # reported, never raised from the watchdog
                errors.append(err)

        worker = threading.Thread(target=call, name="snakeocp-hard-stop-save", daemon=True)
        worker.start()
        worker.join(budget)
        if worker.is_alive():
            _say(f"snakeocp {label}: saving the partial result took over {budget:g} s; "
                 f"not saved")
        elif errors:
            err = errors[0]
            _say(f"snakeocp {label}: could not save the partial result: "
                 f"{type(err).__name__}: {' '.join(str(err).split())}")


def _say(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


@contextlib.contextmanager
def hard_stop_on_sigint(label: str, grace: float = 1.0):
    """Inside the block, exit with status 130 if SIGINT is not handled within ``grace`` s.

    Outside the main thread, or when SIGINT is not handled by Python (ignored, as
    for a background job), nothing is installed.

    Args:
        label: the command, for the message.
        grace: seconds the Python-level handler has to run after SIGINT arrives.
    """
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    handled, done = threading.Event(), threading.Event()
    reader, writer = _wakeup_pair()

    def on_sigint(signum, frame):
        handled.set()
        previous(signum, frame)

    def watch():
        while not done.is_set():
            try:
                data = reader.recv(64)           # blocks until a signal or the block's end
            except OSError:
                return
            if not data:
                return
            if signal.SIGINT in data and not handled.wait(grace) and not done.is_set():
                _say(f"snakeocp {label}: interrupted inside a computation that cannot stop "
                     f"sooner; exiting now (files already written are kept)")
                _run_hard_stop_callbacks(label, SAVE_BUDGET)
                os._exit(130)

    try:
        old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    except (ValueError, OSError):
        reader.close()
        writer.close()
        yield
        return
    signal.signal(signal.SIGINT, on_sigint)
    thread = threading.Thread(target=watch, name="snakeocp-sigint-watch", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        signal.signal(signal.SIGINT, previous)
        signal.set_wakeup_fd(old_fd)
        try:
            writer.send(b"\0")     # wakes the watchdog, which sees ``done`` and ends
        except OSError:
            pass
        thread.join(1.0)
        reader.close()
        writer.close()


class _PipeEnd:
    """One end of an ``os.pipe`` with the two socket methods the watchdog uses."""

    def __init__(self, fd: int):
        self.fd = fd

    def fileno(self) -> int:
        return self.fd

    def recv(self, n: int) -> bytes:
        return os.read(self.fd, n)

    def send(self, data: bytes) -> int:
        return os.write(self.fd, data)

    def close(self) -> None:
        try:
            os.close(self.fd)
        except OSError:
            pass


def _wakeup_pair():
    """``(reader, writer)`` for :func:`signal.set_wakeup_fd`, the writer non-blocking:
    a pipe on POSIX (importing ``socket`` costs a short command 4 ms), else a socket
    pair (Windows takes only a socket)."""
    if os.name == "posix":
        r, w = os.pipe()
        os.set_blocking(w, False)
        return _PipeEnd(r), _PipeEnd(w)
    import socket
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    return reader, writer
