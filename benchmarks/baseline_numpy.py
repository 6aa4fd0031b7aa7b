"""The program a user writes today: numpy right-hand sides and scipy's RK45.

Written from the equations, independently of ``snakeocp.models`` (no CasADi,
no shared code): it is the baseline the benchmarks measure snakeocp against,
and a second derivation the benchmarks check snakeocp's closed loop against.

Complex model (Section II and [1]), Newton-Euler with the joint constraint
forces kept as unknowns. Per link ``i`` (centre ``(X_i, Y_i)``, angle
``theta_i``, half length ``l``, ``s_i = sin theta_i``, ``c_i = cos theta_i``):

    m Xdd_i = fx_i + hx_i - hx_{i-1}                  joint force h_i acts on link i
    m Ydd_i = fy_i + hy_i - hy_{i-1}                  and -h_i on link i+1
    J thdd_i = l c_i (hy_i + hy_{i-1}) - l s_i (hx_i + hx_{i-1})
               + u_{i-1} - u_i - lambda_1 thdd_i - lambda_2 thd_i - lambda_3 |thd_i| thd_i
    X_{i+1} - X_i = l (c_i + c_{i+1}),  Y_{i+1} - Y_i = l (s_i + s_{i+1})   (differentiated twice)
    thdd_{i+1} - thdd_i = ubar_i                      PD law (41), computed torques

with the fluid force on each link: added mass ``-mu_n n (n . a_i)`` and linear
drag ``-c_t v_t t - c_n v_n n`` (``t = (c, s)``, ``n = (-s, c)``). The
``6N - 3`` unknowns ``[Xdd, Ydd, thdd, hx, hy, u]`` solve one dense linear
system per call (``np.linalg.solve``); the CM acceleration is ``mean(Xdd)``.

Control-oriented model: eq. (40a-h) as printed, explicit in the accelerations
once the PD law fixes ``vdot_phi = ubar``, with the last bracket of (40h) read
as ``k1 c_p phi^T A Dbar v_phi + k1^2/2 phi^T A Dbar vdot_phi`` (the printed
equation swaps ``v_phi`` and ``vdot_phi``; see ``snakeocp/models/control_oriented.py``).

Both take the same state as snakeocp's models so the results compare directly.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["ComplexRHS", "ControlOrientedRHS", "simulate_baseline"]


def _reference(t, alpha, omega, beta, phi0, w):
    arg = omega * t + beta * np.arange(w.size)
    a = alpha * w
    return a * np.sin(arg) + phi0, a * omega * np.cos(arg), -a * omega**2 * np.sin(arg)


class ComplexRHS:
    """``f(t, x)`` of the complex model under the PD law (41), in plain numpy."""

    def __init__(self, n_links, mass, half_length, inertia, c_t, c_n, mu_n,
                 lambda_1, lambda_2, lambda_3, alpha, omega, beta, kp, kd, weights):
        n = self.n = int(n_links)
        self.m, self.l, self.J = mass, half_length, inertia
        self.c_t, self.c_n, self.mu_n = c_t, c_n, mu_n
        self.lam = (lambda_1, lambda_2, lambda_3)
        self.gait = (alpha, omega, beta)
        self.kp, self.kd, self.w = kp, kd, np.asarray(weights, dtype=float)
        self.phi0 = 0.0
        # unknown layout: [Xdd (n), Ydd (n), thdd (n), hx (n-1), hy (n-1), u (n-1)]
        self.iX, self.iY, self.iT = np.arange(n), n + np.arange(n), 2 * n + np.arange(n)
        self.ihx, self.ihy = 3 * n + np.arange(n - 1), 4 * n - 1 + np.arange(n - 1)
        self.iu = 5 * n - 2 + np.arange(n - 1)
        size = self.size = 6 * n - 3
        tmpl = np.zeros((size, size))
        j = np.arange(n - 1)
        # force rows: - (h_i - h_{i-1}) on link i
        tmpl[self.iX[j], self.ihx] = -1.0
        tmpl[self.iX[j + 1], self.ihx] = 1.0
        tmpl[self.iY[j], self.ihy] = -1.0
        tmpl[self.iY[j + 1], self.ihy] = 1.0
        # torque rows: (J + lambda_1) thdd - (u_{i-1} - u_i) - moments of h
        tmpl[self.iT, self.iT] = inertia + lambda_1
        tmpl[self.iT[j], self.iu] = 1.0
        tmpl[self.iT[j + 1], self.iu] = -1.0
        # constraint rows (rows 3n .. 5n-3) and PD rows (5n-2 ..)
        self.rcx, self.rcy = 3 * n + j, 4 * n - 1 + j
        self.rpd = 5 * n - 2 + j
        tmpl[self.rcx, self.iX[j + 1]] = 1.0
        tmpl[self.rcx, self.iX[j]] = -1.0
        tmpl[self.rcy, self.iY[j + 1]] = 1.0
        tmpl[self.rcy, self.iY[j]] = -1.0
        tmpl[self.rpd, self.iT[j + 1]] = 1.0
        tmpl[self.rpd, self.iT[j]] = -1.0
        self.template = tmpl
        self.j = j

    def link_velocities(self, theta, theta_d, pd):
        """Link-centre velocities with mean(Xd) = p_x dot from the joint constraints."""
        l = self.l
        s = np.sin(theta)
        c = np.cos(theta)
        dX = -l * (s[:-1] * theta_d[:-1] + s[1:] * theta_d[1:])
        dY = l * (c[:-1] * theta_d[:-1] + c[1:] * theta_d[1:])
        Xd = np.concatenate([[0.0], np.cumsum(dX)])
        Yd = np.concatenate([[0.0], np.cumsum(dY)])
        return Xd - Xd.mean() + pd[0], Yd - Yd.mean() + pd[1]

    def accelerations(self, t, x):
        """Solve the Newton-Euler system: ``(thdd, pdd, u)``."""
        n, l, m, mu = self.n, self.l, self.m, self.mu_n
        j = self.j
        theta, theta_d, pd = x[:n], x[n + 2:2 * n + 2], x[2 * n + 2:]
        s, c = np.sin(theta), np.cos(theta)
        Xd, Yd = self.link_velocities(theta, theta_d, pd)
        vt = c * Xd + s * Yd
        vn = -s * Xd + c * Yd
        fdx = -self.c_t * vt * c + self.c_n * vn * s
        fdy = -self.c_t * vt * s - self.c_n * vn * c

        M = self.template.copy()
        iX, iY, iT = self.iX, self.iY, self.iT
        M[iX, iX] = m + mu * s * s
        M[iX, iY] = -mu * s * c
        M[iY, iX] = -mu * s * c
        M[iY, iY] = m + mu * c * c
        # moments of the joint forces: -l c_i (hy_i + hy_{i-1}) + l s_i (hx_i + hx_{i-1})
        M[iT[j], self.ihx] = l * s[j]
        M[iT[j + 1], self.ihx] = l * s[j + 1]
        M[iT[j], self.ihy] = -l * c[j]
        M[iT[j + 1], self.ihy] = -l * c[j + 1]
        M[self.rcx, iT[j]] = l * s[j]
        M[self.rcx, iT[j + 1]] = l * s[j + 1]
        M[self.rcy, iT[j]] = -l * c[j]
        M[self.rcy, iT[j + 1]] = -l * c[j + 1]

        lam1, lam2, lam3 = self.lam
        phi = theta[1:] - theta[:-1]
        phid = theta_d[1:] - theta_d[:-1]
        r, rd, rdd = _reference(t, *self.gait, self.phi0, self.w)
        ubar = rdd + self.kd * (rd - phid) + self.kp * (r - phi)   # eq. (41)
        rhs = np.empty(self.size)
        rhs[iX] = fdx
        rhs[iY] = fdy
        rhs[iT] = -lam2 * theta_d - lam3 * np.abs(theta_d) * theta_d
        td2 = theta_d * theta_d
        rhs[self.rcx] = -l * (c[j] * td2[j] + c[j + 1] * td2[j + 1])
        rhs[self.rcy] = -l * (s[j] * td2[j] + s[j + 1] * td2[j + 1])
        rhs[self.rpd] = ubar
        z = np.linalg.solve(M, rhs)
        thdd = z[iT]
        pdd = np.array([z[iX].mean(), z[iY].mean()])
        return thdd, pdd, z[self.iu]

    def __call__(self, t, x):
        n = self.n
        thdd, pdd, _ = self.accelerations(t, x)
        return np.concatenate([x[n + 2:], thdd, pdd])


class ControlOrientedRHS:
    """``f(t, x)`` of eq. (40) under the PD law (41), in plain numpy."""

    def __init__(self, n_links, mass, link_length, c_t, c_n, mu_n, lambda_1, lambda_2,
                 lambda_3, alpha, omega, beta, kp, kd, weights):
        n = self.n = int(n_links)
        self.m, self.l = mass, link_length
        self.c_t, self.c_n, self.mu_n = c_t, c_n, mu_n
        self.lam = (lambda_1, lambda_2, lambda_3)
        self.gait = (alpha, omega, beta)
        self.kp, self.kd, self.w = kp, kd, np.asarray(weights, dtype=float)
        self.phi0 = 0.0
        A = np.zeros((n - 1, n))
        D = np.zeros((n - 1, n))
        i = np.arange(n - 1)
        A[i, i] = A[i, i + 1] = 1.0
        D[i, i], D[i, i + 1] = 1.0, -1.0
        Dbar = D.T @ np.linalg.inv(D @ D.T)
        self.ADT = A @ D.T
        self.ADbar = A @ Dbar
        self.k1 = mu_n / link_length
        self.k2 = n * mass + n * mu_n
        self.c_p = (c_n - c_t) / (2 * link_length)

    def __call__(self, t, x):
        n, m = self.n, self.m
        k1, k2, c_p, c_t, c_n = self.k1, self.k2, self.c_p, self.c_t, self.c_n
        lam1, lam2, lam3 = self.lam
        phi, theta = x[:n - 1], x[n - 1]
        v_phi = x[n + 2:2 * n + 1]
        v_theta, v_t, v_n = x[2 * n + 1], x[2 * n + 2], x[2 * n + 3]
        r, rd, rdd = _reference(t, *self.gait, self.phi0, self.w)
        dv_phi = rdd + self.kd * (rd - v_phi) + self.kp * (r - phi)     # (41)
        s = phi.sum()                                                   # ebar^T phi
        k3 = 1.0 / (n * m * k2 - (k1 * s) ** 2)
        P_v = phi @ (self.ADbar @ v_phi)
        P_dv = phi @ (self.ADbar @ dv_phi)
        dv_theta = -lam1 / (1 + lam3) * v_theta + lam2 / ((n - 1) * (1 + lam3)) * v_t * s
        dv_t = (k3 * (k1 * 2 * c_p * s**2 - k2 * c_t * n) * v_t
                + k3 * (k2 * 2 * c_p * s - k1 * c_n * n * s) * v_n
                - k3 * (k2 * k1 / 2 * P_dv + k2 * c_p * P_v))                 # (40g)
        dv_n = (k3 * (n * m * 2 * c_p * s - k1 * c_t * n * s) * v_t
                + k3 * (k1 * 2 * c_p * s**2 - n**2 * m * c_n) * v_n
                - s * k3 * (k1 * c_p * P_v + k1**2 / 2 * P_dv))                # (40h), corrected
        ct, st = np.cos(theta), np.sin(theta)
        return np.concatenate([v_phi, [v_theta, v_t * ct - v_n * st, v_t * st + v_n * ct],
                               dv_phi, [dv_theta, dv_t, dv_n]])

    def actuator_forces(self, t, x):
        """``u`` from (40e) given the accelerations (for power; not needed to integrate)."""
        n = self.n
        dx = self(t, x)
        phi, v_phi, v_t = x[:n - 1], x[n + 2:2 * n + 1], x[2 * n + 2]
        dv_phi, dv_t = dx[n + 2:2 * n + 1], dx[2 * n + 2]
        k = n / self.k2
        rhs = dv_phi + self.c_n * k * v_phi - k * (self.k1 / 2 * dv_t
                                                    + self.c_p * v_t) * (self.ADT @ phi)
        D = np.zeros((n - 1, n))
        i = np.arange(n - 1)
        D[i, i], D[i, i + 1] = 1.0, -1.0
        return np.linalg.solve(k * D @ D.T, rhs)


def simulate_baseline(rhs, offset_segments, timepts, x0, rtol, atol, method="RK45"):
    """Integrate ``rhs`` with ``solve_ivp`` segment by segment of the offset schedule.

    ``offset_segments`` is ``[(t_a, t_b, phi_0), ...]`` covering ``timepts``.
    Returns ``(t, x (K, n_x), stats)``.
    """
    ts, xs = [], []
    x = np.asarray(x0, dtype=float)
    nfev = 0
    for ta, tb, phi0 in offset_segments:
        rhs.phi0 = phi0
        inside = timepts[(timepts > ta) & (timepts < tb)]
        grid = np.concatenate([[ta], inside, [tb]])
        sol = solve_ivp(rhs, (ta, tb), x, method=method, t_eval=grid, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed in [{ta}, {tb}]: {sol.message}")
        nfev += sol.nfev
        if not ts:
            ts.append(sol.t[:1])
            xs.append(sol.y.T[:1])
        keep = np.isin(sol.t[1:], timepts)
        ts.append(sol.t[1:][keep])
        xs.append(sol.y.T[1:][keep])
        x = sol.y[:, -1]
    return np.concatenate(ts), np.concatenate(xs), {"nfev": nfev}
