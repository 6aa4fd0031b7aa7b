"""Eigenvalues and controllability at the straight configuration.

Two operating points, both with every joint straight (``phi = 0``):

* **at rest**: all velocities zero, a true equilibrium of both models;
* **steady straight motion** at forward speed ``U``: the straight robot moving
  along its axis. Coasting, it would decelerate under tangential drag, so it
  is made an equilibrium by a constant tow force along the body that cancels
  the drag (``balance=True`` in :func:`~snakeocp.analysis.linearise`).

At each point the open-loop linearisation (joint torques/forces as inputs) and
the closed-loop one (joint PD (41) on commanded accelerations) are computed.
Position and heading are cyclic coordinates (no force depends on them), so
their columns of ``A`` vanish and they contribute zero eigenvalues; so do the
joint coordinates in open loop, because nothing stiffens the joints. With the
PD closed, each joint error obeys ``e'' + k_d e' + k_p e = 0`` exactly, giving
the eigenvalues ``(-k_d +- sqrt(k_d^2 - 4 k_p))/2``, each N-1 times.

Controllability of the shape dynamics: the output-controllability of
``y = (phi, phi_dot) = (S q, S v)`` from the open-loop inputs, measured with
the finite-horizon Gramian ``W(T) = int_0^T e^{A s} B B^T e^{A^T s} ds``
(the infinite-horizon Gramian does not exist because of the marginal modes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..models.base import Model
from ..params import check_finite, check_nonnegative
from .linearise import linearise, linearise_closed_loop

__all__ = ["straight_state", "StraightAnalysis", "analyse_straight", "finite_horizon_gramian",
           "shape_controllability", "pd_eigenvalues", "uncontrollable_modes"]


def straight_state(model: Model, forward_velocity: float = 0.0) -> np.ndarray:
    """State with all joints straight, heading 0, moving at ``forward_velocity`` along +x.

    Args:
        model: the model (its planar layout says where the CM velocity sits).
        forward_velocity: U [m/s].
    """
    x = np.zeros(model.n_x)
    # at heading 0 the first CM velocity component is the forward one, in the
    # world frame (p_x_dot) as in the body frame (v_t)
    x[model.planar.velocity] = forward_velocity
    return x


def pd_eigenvalues(kp: float, kd: float) -> np.ndarray:
    """Roots of s^2 + k_d s + k_p: the exact joint-error eigenvalues under (41).

    Args:
        kp: k_p [1/s^2].
        kd: k_d [1/s].
    """
    return np.roots([1.0, kd, kp]).astype(complex)


def finite_horizon_gramian(A: np.ndarray, B: np.ndarray, horizon: float) -> np.ndarray:
    """``W(T) = int_0^T e^{A s} B B^T e^{A^T s} ds`` by Van Loan's block exponential.

    Args:
        A, B: the state and input matrices.
        horizon: T [s].
    """
    n = A.shape[0]
    blk = np.block([[-A, B @ B.T], [np.zeros((n, n)), A.T]]) * horizon
    E = scipy.linalg.expm(blk)
    W = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (W + W.T)


def uncontrollable_modes(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> list:
    """The eigenvalues of ``A`` that ``B`` cannot move, by the PBH test.

    ``lambda`` is uncontrollable when ``[A - lambda I, B]`` loses rank; the rank
    is read from singular values above ``tol`` of the largest. Unlike the rank of
    the Kalman matrix ``control.ctrb(A, B) = [B, AB, ..., A^(n-1) B]``, whose
    columns grow like ``|lambda|^k`` and span 16 decades for these models (so its
    numerical rank is far too low), this test is well conditioned; it agrees
    with the finite-horizon Gramian's rank.

    Args:
        A, B: the state and input matrices.
        tol: relative singular-value threshold.

    Returns:
        ``[(lambda, deficiency), ...]``, one entry per distinct uncontrollable
        eigenvalue (eigenvalues within 1e-6 are one); the controllable subspace
        has dimension ``n - sum(deficiency)``.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n = A.shape[0]
    distinct: list = []
    for lam in np.linalg.eigvals(A):
        if not any(abs(lam - mu) < 1e-6 * max(1.0, abs(mu)) for mu in distinct):
            distinct.append(lam)
    out = []
    for lam in distinct:
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        deficiency = int(n - np.sum(sv > tol * sv[0]))
        if deficiency:
            out.append((complex(lam) if abs(lam.imag) > 0 else float(lam.real), deficiency))
    return out


def shape_controllability(model: Model, A: np.ndarray, B: np.ndarray,
                          horizon: float) -> dict:
    """Rank and Gramian condition number of the shape output ``(S q, S v)``.

    Ranks are numerical ranks of the finite-horizon Gramian (singular values above
    1e-12 of the largest); ``uncontrollable_directions`` names the state that
    dominates each near-null direction of the full-state Gramian.

    Args:
        model: the model (joint selector and state names).
        A, B: its open-loop linearisation.
        horizon: the Gramian's horizon T [s].
    """
    S = model.joint_selector
    nq = model.n_q
    C = np.zeros((2 * S.shape[0], 2 * nq))
    C[:S.shape[0], :nq] = S
    C[S.shape[0]:, nq:] = S
    Wfull = finite_horizon_gramian(A, B, horizon)
    W = C @ Wfull @ C.T
    sv = np.linalg.svd(W, compute_uv=False)
    rank = int(np.sum(sv > sv[0] * 1e-12))
    # the whole state: which directions the inputs cannot reach (to first order)
    lam, U = np.linalg.eigh(Wfull)
    null = lam < lam[-1] * 1e-12
    names = model.state_names
    weak = sorted({names[int(np.argmax(np.abs(U[:, k])))] for k in np.flatnonzero(null)})
    return {"dimension": C.shape[0], "rank": rank,
            "gramian_condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"),
            "gramian_horizon": float(horizon),
            "gramian_singular_values": sv,
            "full_state_rank": int(np.sum(~null)),
            "full_state_dimension": int(A.shape[0]),
            "uncontrollable_directions": weak}


@dataclass
class StraightAnalysis:
    """Eigenvalues at the straight configuration, open and closed loop.

    ``eigenvalues`` maps ``rest_open_loop``, ``rest_closed_loop``,
    ``moving_open_loop``, ``moving_closed_loop`` to complex arrays sorted by
    decreasing real part.
    """

    model: str
    forward_velocity: float
    kp: float
    kd: float
    eigenvalues: dict = field(default_factory=dict)
    controllability: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        right = ", ".join(f"{k}: {max(w.real):.4g}" for k, w in self.eigenvalues.items()
                          if len(w))
        return (f"StraightAnalysis(model={self.model!r}, forward_velocity="
                f"{self.forward_velocity:g} m/s, kp={self.kp:g}, kd={self.kd:g}, "
                f"largest real part {{{right}}})")

    def to_dict(self) -> dict:
        def eig_list(w):
            return [{"real": float(z.real), "imag": float(z.imag)} for z in w]
        return {"model": self.model, "forward_velocity": self.forward_velocity,
                "kp": self.kp, "kd": self.kd,
                "eigenvalues": {k: eig_list(v) for k, v in self.eigenvalues.items()},
                "controllability": {k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv)
                                        for kk, vv in c.items()}
                                    for k, c in self.controllability.items()}}


def analyse_straight(model: Model, params=None, *, forward_velocity: float = 0.1,
                     kp: float = 200.0, kd: float = 50.0,
                     horizon: float = 3.0) -> StraightAnalysis:
    """Eigenvalues and shape controllability at rest and at ``forward_velocity``.

    Args:
        model: the model.
        params: coefficients (None: the model's preset).
        forward_velocity: U of the moving operating point [m/s].
        kp, kd: the gains of the joint PD (41).
        horizon: horizon of the controllability Gramian [s].
    """
    if not isinstance(model, Model):
        raise TypeError(f"model must be a Model (snakeocp.make_model), got "
                        f"{type(model).__name__} {model!r}")
    forward_velocity = check_finite("forward_velocity", forward_velocity)
    kp, kd = check_nonnegative("kp", kp), check_nonnegative("kd", kd)
    if not check_finite("horizon", horizon) > 0:
        raise ValueError(f"horizon must be > 0 s, got {horizon!r}")
    res = StraightAnalysis(model.name, float(forward_velocity), kp, kd)
    for label, U in (("rest", 0.0), ("moving", float(forward_velocity))):
        x = straight_state(model, U)
        try:
            ol = linearise(model, x, None, params, balance=True)
            cl = linearise_closed_loop(model, x, params, kp=kp, kd=kd, balance=True)
            for kind, sys in (("open_loop", ol), ("closed_loop", cl)):
                w = np.linalg.eigvals(sys.A)
                res.eigenvalues[f"{label}_{kind}"] = w[np.argsort(-w.real)]
            res.controllability[label] = shape_controllability(model, ol.A, ol.B, horizon)
        except np.linalg.LinAlgError as err:
            raise ValueError(f"the straight motion at forward_velocity = {U!r} m/s (kp = "
                             f"{kp!r}, kd = {kd!r}) cannot be analysed: {err} (a non-finite "
                             "linearisation; give physical values)") from None
    return res
