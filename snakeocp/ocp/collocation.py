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

from ..params import check_integer
from .transcription import TranscribedNLP

__all__ = ["DirectCollocation", "SCHEMES", "lagrange_values"]

SCHEMES = ("radau", "legendre")


def lagrange_values(nodes, s: float) -> np.ndarray:
    """Values at ``s`` of the Lagrange basis polynomials on ``nodes`` (distinct).

    Args:
        nodes: the interpolation nodes, (m+1,).
        s: where to evaluate the basis.

    From CasADi's ``collocation_coeff``, whose end-value vector ``D`` is the basis on
    ``[0, r_1, .., r_m]`` evaluated at 1. Lagrange interpolation commutes with affine
    maps of time, so the map ``t -> (t - n_0) / (s - n_0)`` (``n_0`` to 0, ``s`` to 1)
    turns the basis on ``nodes`` at ``s`` into that ``D`` for the mapped nodes.
    """
    nodes = np.asarray(nodes, dtype=float)
    s = float(s)
    if nodes.size == 1:
        return np.ones(1)
    if s == nodes[0]:
        return np.eye(nodes.size)[0]
    roots = (nodes[1:] - nodes[0]) / (s - nodes[0])
    return np.array(ca.collocation_coeff(roots.tolist())[1], dtype=float).ravel()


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
            check_integer(name, val)                       # a whole number, named if not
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
        D[r] = state basis r at the interval end (both ``casadi.collocation_coeff``),
        B[j] = weight of point j in the quadrature on the d points (unit interval).

        CasADi's third table integrates the state basis of the nodes 1..d and leaves
        out node 0's weight, which is not zero for Radau with d = 1 (it gives 1/2
        where the point rule gives 1). The point rule follows from C and D: the
        integral of the polynomial q through the point values y is P(1) for the
        state polynomial P with P(0) = 0 and P' = q at the points, i.e. nodes z with
        z C[1:] = y, so B = C[1:]^-1 D[1:].
        """
        C, D, _ = ca.collocation_coeff(self.points.tolist())
        C, D = np.array(C, dtype=float), np.array(D, dtype=float).ravel()
        return C, D, np.linalg.solve(C[1:, :], D[1:])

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
        d collocation-point values (algebraic variables).

        Args:
            tau_local: local times, (M,).
        Returns:
            ``(Ls, La)``, (M, d+1) and (M, d).
        """
        tau_local = np.atleast_1d(np.asarray(tau_local, dtype=float))
        Ls = np.array([lagrange_values(self.nodes, t) for t in tau_local])
        La = np.array([lagrange_values(self.points, t) for t in tau_local])
        return Ls.reshape(tau_local.size, -1), La.reshape(tau_local.size, -1)

    def point_basis(self, tau):
        """The basis of the polynomial through the d collocation-point values as a
        symbolic (SX or MX) column of d expressions in the local time ``tau``.

        Args:
            tau: the local time in [0, 1] of an interval, a scalar symbol.

        The monomial coefficients are the inverse of the Vandermonde matrix of the
        points (d <= 9 points in (0, 1]); at the points the basis is the identity.
        """
        d = self.degree
        coeff = np.linalg.inv(np.vander(self.points, d, increasing=True))  # tau^k of L_r
        powers = ca.vertcat(*[tau**k for k in range(d)])
        return ca.mtimes(ca.DM(coeff.T), powers)

    def transcribe(self, problem):
        """The NLP of ``problem`` under this transcription (the method owns the
        transcription, as in rockit).

        Args:
            problem: the :class:`~snakeocp.ocp.GaitProblem`.
        Returns:
            a :class:`~snakeocp.ocp.transcription.TranscribedNLP`.
        """
        return TranscribedNLP(problem, self)

    def describe(self) -> dict:
        """The transcription as a JSON-ready dict."""
        return {"intervals": self.intervals, "degree": self.degree, "scheme": self.scheme}
