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
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["hard_stop_on_sigint"]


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
                sys.stderr.write(f"snakeocp {label}: interrupted inside a computation that "
                                 f"cannot stop sooner; exiting now (files already written "
                                 f"are kept)\n")
                sys.stderr.flush()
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
