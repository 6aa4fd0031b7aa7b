"""The plant's gradients for the gait-parameter MPC's modifiers, from the plant's
own measured history (dual modifier adaptation).

Each settled measurement (the plant's mean forward velocity and mean power over
one gait period, taken after the gait in force has been held for a period, so
that the plant's transient after a change is over) is one point
``(theta_j, v_j, P_j)``. The gradients at the gait in force ``theta_k`` are a
least-squares fit of an affine model over the last ``K`` points, in the scaled
coordinates ``z = (theta - theta_k) / sigma``::

    min_{c, h}  sum_j (y_j - c - h . z_j)^2 + mu K |h - h_0|^2,   g = h / sigma

with ``h_0`` the predictor's gradient scaled to the plant (``r grad yhat_k``): a
ridge that decides only the directions the history has not explored (its
centred spread below ``sqrt(mu)``). Nothing here simulates the plant.

What keeps the history informative (the "dual" part): until it holds a point
for the start gait and one for each probe (four points)
the controller probes the start gait along each fitted entry of ``theta`` in
turn
(``probe sigma_i``, no solve); afterwards, when the history together with the
planned gait is spread less than half of what the excitation may move along some
direction, the planned gait is moved along that direction: by at most
``excitation sigma``, and by at most ``excitation_power`` of the budget in the
fitted power to first order, its sign away from the history's mean. A small,
bounded excitation on top of the trust region's step: at full size along the
budget's tangent (where the speed changes only to second order at the optimum),
small across it. Without the move across it the history is spread along the
power gradient only by the NLP's own steps, which answer the last measurement's
error, and the fitted power gradient came out 44 % low (a closed-loop fit's
bias) in a 180 s run.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["GaitHistory", "FITTED"]

#: the entries of ``theta`` the history fits: ``alpha, omega, beta``. The offset's
#: gradients are taken as zero: by the plant's mirror symmetry (``phi_0 -> -phi_0``
#: mirrors the motion) its steady speed and power are even in the offset, so both
#: gradients vanish when swimming straight (``phi_0 = 0``, where the MPC starts and
#: stays); a probe of the offset would only turn the robot, a one-sided history
#: reads its curvature as a gradient (measured: a drift of 0.9 deg, -1e-4 m/s over
#: a 180 s run), and the predictor's gradient from a state off the symmetry is not
#: zero (a drift of -1 deg per update when it stood in)
FITTED = 3


class GaitHistory:
    """The last ``size`` settled measurements ``(theta, v, P)`` of the plant.

    Args:
        size: ``K``, the points kept (at least 5: four gradients and a value).
        scale: ``sigma``, the scale of each entry of ``theta``.
        fitted: how many leading entries of ``theta`` the fit, the probes and the
            excitation cover (default 3: ``alpha, omega, beta``; the offset's
            gradients are the prior's, see :data:`FITTED`).
    """

    def __init__(self, size: int, scale, fitted: int = 3):
        if int(size) < 5:
            raise ValueError(f"the history must keep at least 5 points, got {size!r}")
        self.scale = np.asarray(scale, dtype=float)
        self.fitted = int(fitted)
        self.points: deque = deque(maxlen=int(size))

    def __len__(self) -> int:
        return len(self.points)

    def add(self, theta, v: float, P: float) -> None:
        """Add one settled measurement.

        Args:
            theta: the gait in force during the measurement.
            v: the plant's mean forward velocity over the period [m/s].
            P: the plant's mean power over the period [W].
        """
        self.points.append((np.array(theta, dtype=float), float(v), float(P)))

    def _scaled(self, theta_k) -> np.ndarray:
        f = self.fitted
        return np.array([(th[:f] - theta_k[:f]) / self.scale[:f] for th, _, _ in self.points])

    def fit(self, theta_k, priors, regularisation: float) -> tuple[np.ndarray, ...]:
        """``(g_v, g_P)``: the fitted gradients at ``theta_k`` (module docstring; the
        entries past ``fitted`` zero, :data:`FITTED`).

        Args:
            theta_k: the gait in force.
            priors: ``(g_v0, g_P0)``, the gradients the ridge pulls towards (their
                fitted entries).
            regularisation: ``mu``, the ridge's weight per point (scaled units).
        """
        f = self.fitted
        Z = self._scaled(np.asarray(theta_k, dtype=float))
        n = len(Z)
        Zc = Z - Z.mean(axis=0)
        A = Zc.T @ Zc + regularisation * n * np.eye(f)
        out = []
        for col, prior in zip((1, 2), priors):
            y = np.array([p[col] for p in self.points])
            g = np.zeros(4)                               # the offset's: zero (FITTED)
            h0 = np.asarray(prior, dtype=float)[:f] * self.scale[:f]
            b = Zc.T @ (y - y.mean()) + regularisation * n * h0
            try:
                h = np.linalg.solve(A, b)
            except np.linalg.LinAlgError:              # no ridge and a flat history
                h = np.linalg.lstsq(A, b, rcond=None)[0]
            g[:f] = h / self.scale[:f]
            out.append(g)
        return tuple(out)

    def excitation(self, theta_new, amplitude: float, power_gradient=None,
                   power_step: float = np.inf) -> np.ndarray:
        """The move added to the planned gait ``theta_new``: ``amplitude sigma u``
        with ``|g_P . move| <= power_step``, along the direction ``u`` in which the
        history with ``theta_new`` is spread least compared with what such a move
        may cover there (its sign away from the history's mean); zeros when it is
        spread at least half that everywhere.

        In the scaled coordinates the allowed moves form an ellipsoid, a ball of
        radius ``amplitude`` pressed to ``power_step / |h_P|`` along ``h_P = g_P
        sigma``; measured in its own axes (``w = W z``) it is a ball again, and the
        history's spread is compared there.

        Args:
            theta_new: the planned gait.
            amplitude: the excitation in units of ``sigma``.
            power_gradient: the fitted power gradient ``g_P`` (None: no power bound).
            power_step: the most the excitation may change the power to first order.
        """
        f = self.fitted
        out = np.zeros(4)
        if amplitude <= 0:
            return out
        Z = np.vstack([self._scaled(np.asarray(theta_new, dtype=float)), np.zeros(f)])
        W = np.eye(f)
        if power_gradient is not None:
            h = np.asarray(power_gradient, dtype=float)[:f] * self.scale[:f]
            norm = np.linalg.norm(h)
            kappa = amplitude * norm / power_step if norm > 0 else 0.0
            if kappa > 1:
                n = h / norm
                W = W + (kappa - 1) * np.outer(n, n)
        Y = Z @ W.T
        mean = Y.mean(axis=0)
        w, V = np.linalg.eigh((Y - mean).T @ (Y - mean) / len(Y))
        if w[0] >= (amplitude / 2) ** 2:
            return out
        u = V[:, 0]
        side = 1.0 if -float(u @ mean) >= 0 else -1.0   # theta_new sits at w = 0
        out[:f] = self.scale[:f] * np.linalg.solve(W, amplitude * side * u)
        return out
