"""Direct collocation on one gait period: the transcription object.

The period is mapped to normalised time ``tau`` in [0, 1] and split into
``intervals`` equal intervals. On each interval the state is the polynomial of
degree ``degree`` through its value at the interval start and at ``degree``
collocation points (Gauss-Radau or Gauss-Legendre roots). The dynamics are
enforced at the collocation points; integrals over the period (mean speed, mean
power) use the quadrature on the same points (Radau: exact to degree 2d-2,
Legendre: 2d-1).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["DirectCollocation", "SCHEMES"]

SCHEMES = ("radau", "legendre")


def _lagrange_basis(nodes: np.ndarray) -> list[np.poly1d]:
    basis = []
    for r, tr in enumerate(nodes):
        poly = np.poly1d([1.0])
        for s, ts in enumerate(nodes):
            if s != r:
                poly *= np.poly1d([1.0, -ts]) / (tr - ts)
        basis.append(poly)
    return basis


@dataclass(frozen=True)
class DirectCollocation:
    """Collocation on ``intervals`` equal intervals of the period.

    Attributes:
        intervals: number of intervals K (>= 2).
        degree: collocation degree d, points per interval (1..9).
        scheme: ``"radau"`` (Gauss-Radau IIA, stiffly accurate, the last point is
            the interval end) or ``"legendre"`` (Gauss-Legendre, order 2d).
    """

    intervals: int = 20
    degree: int = 3
    scheme: str = "radau"

    def __post_init__(self):
        for name, val, lo, hi in (("intervals", self.intervals, 2, 2000),
                                  ("degree", self.degree, 1, 9)):
            if isinstance(val, bool) or int(val) != val or not lo <= int(val) <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {val!r}")
            object.__setattr__(self, name, int(val))
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")

    # ------------------------------------------------------------------ tables
    @property
    def points(self) -> np.ndarray:
        """Collocation points in (0, 1] of one interval, shape (d,)."""
        return np.array(ca.collocation_points(self.degree, self.scheme), dtype=float)

    @property
    def nodes(self) -> np.ndarray:
        """Interpolation nodes ``[0, tau_1, .., tau_d]`` of the state polynomial."""
        return np.concatenate([[0.0], self.points])

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(C, D, B)``: C[r, j] = derivative of state basis r at point j (j = 1..d),
        D[r] = state basis r at the interval end, B[j] = quadrature weight of point j
        (on the unit interval)."""
        basis = _lagrange_basis(self.nodes)
        pts = self.points
        C = np.array([[b.deriv()(t) for t in pts] for b in basis])
        D = np.array([b(1.0) for b in basis])
        B = np.array([b.integ()(1.0) for b in _lagrange_basis(pts)])
        return C, D, B

    @property
    def h(self) -> float:
        """Interval length in normalised time."""
        return 1.0 / self.intervals

    def collocation_times(self) -> np.ndarray:
        """Normalised times of all collocation points, shape (K, d)."""
        k = np.arange(self.intervals)[:, None]
        return (k + self.points[None, :]) * self.h

    # ---------------------------------------------------------- interpolation
    def interpolation_matrices(self, tau_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Matrices evaluating, at local times ``tau_local`` in [0, 1] of an interval,
        the state polynomial (from its d+1 node values) and the polynomial through the
        d collocation-point values (algebraic variables)."""
        tau_local = np.asarray(tau_local, dtype=float)
        Ls = np.array([[b(t) for b in _lagrange_basis(self.nodes)] for t in tau_local])
        La = np.array([[b(t) for b in _lagrange_basis(self.points)] for t in tau_local])
        return Ls, La

    def describe(self) -> dict:
        return {"intervals": self.intervals, "degree": self.degree, "scheme": self.scheme}
