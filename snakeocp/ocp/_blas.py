"""The thread count of the OpenBLAS that CasADi ships for IPOPT's MUMPS.

On the banded KKT systems of the gait problems (a few thousand unknowns) the
OpenBLAS thread pool gave no wall-clock gain and doubled the CPU time on a
2-core machine (N = 10 complex model, 10 intervals: 1.43 s CPU / 0.93 s wall with
the default pool, 0.72 s / 0.72 s with one thread), and made the iteration
count vary from run to run. :func:`blas_threads` sets the count for the duration
of a solve and restores it afterwards. Where the library is not found (another
platform or build) it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os

import casadi as ca

__all__ = ["blas_threads"]

_LIB = None
_SEARCHED = False


def _candidates(folder):
    """Library files to try, the one already mapped into this process first: the
    copies in CasADi's folder are distinct files, and loading one that IPOPT did
    not load would create a second, unused OpenBLAS."""
    found = []
    try:
        with open("/proc/self/maps") as fh:
            for line in fh:
                path = line.split()[-1]
                if "libcasadi-tp-openblas" in path and path not in found:
                    found.append(path)
    except OSError:
        pass
    # IPOPT and MUMPS link the soname (libcasadi-tp-openblas.so.0 on Linux)
    for pattern in ("libcasadi-tp-openblas.so.0", "libcasadi-tp-openblas*.dylib",
                    "libcasadi-tp-openblas*.dll", "libcasadi-tp-openblas*.so*"):
        for path in sorted(glob.glob(os.path.join(folder, pattern))):
            if path not in found:
                found.append(path)
    return found


def _openblas():
    global _LIB, _SEARCHED
    if not _SEARCHED:
        _SEARCHED = True
        for path in _candidates(os.path.dirname(ca.__file__)):
            try:
                lib = ctypes.CDLL(path)
                lib.openblas_get_num_threads.restype = ctypes.c_int
                lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
            except (OSError, AttributeError):
                continue
            _LIB = lib
            break
    return _LIB


@contextlib.contextmanager
def blas_threads(n: int | None):
    """Run the enclosed block with ``n`` OpenBLAS threads (``None``: unchanged)."""
    lib = _openblas() if n is not None else None
    if lib is None:
        yield
        return
    before = int(lib.openblas_get_num_threads())
    lib.openblas_set_num_threads(int(n))
    try:
        yield
    finally:
        lib.openblas_set_num_threads(before)
