"""The calibration's transcription: multiple shooting of the closed loop's body states.

Under the PD law (41) on the partially feedback-linearised dynamics the joints
follow ``phi_ddot = ubar`` whatever the fluid coefficients are, so the joint
motion is known in closed form (:func:`snakeocp.closedloop.joint_motion`, linear
in the amplitude map because the reference and the offset scale with it). What
the coefficients shape is the motion of the remaining states ``s = (theta, p_x,
p_y, v_theta, v_t, v_n)``: the reduced closed loop
(:func:`snakeocp.closedloop.body_vector_field`).

One shooting node per sample: ``s`` is integrated over each sample interval by
``substeps`` classical Runge-Kutta steps, the node states are decision
variables tied by continuity constraints, the first node is the rest state the
reference runs start from. The residual of a run is ``W A (y - y_ref)`` per
channel, ``y = [pdot_x, pdot_y, theta]`` (see :mod:`snakeocp.calibration.fit`
for the cost and the filters ``A``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..closedloop import (body_vector_field, full_state, joint_and_body_indices, joint_motion,
                          rk4_body_step)
from ..models.base import Model
from .data import GaitRun
from .derivatives import ShootingDerivatives, sparse_matrix
from .parameterisation import Parameterisation

__all__ = ["CalibrationProblem", "FILTERS", "FitWeights", "period_filter_matrix"]

#: how the residual channels are filtered (see :mod:`snakeocp.calibration.fit`)
FILTERS = ("heading", "all", "none")


@dataclass(frozen=True)
class FitWeights:
    """Scales of the residual channels (the residual is divided by them).

    Attributes:
        velocity: CM velocity scale sigma_v [m/s].
        heading: orientation scale sigma_theta [rad].
    """

    velocity: float = 0.005
    heading: float = math.radians(1.0)

    def __post_init__(self):
        for name in ("velocity", "heading"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"weight scale {name} must be > 0, got {v!r}")

    def vector(self) -> np.ndarray:
        return np.array([1 / self.velocity, 1 / self.velocity, 1 / self.heading])


def _step_function(model: Model, substeps: int) -> ca.Function:
    """``step(s, ju, k, h, p)``: ``substeps`` RK4 steps of the body states over one
    sample interval ``h``; ``ju`` holds the unit-amplitude joint motion at the
    ``2 substeps + 1`` stage times, scaled by the amplitude multiplier ``k``."""
    return model.cached(("calibration_step", substeps),
                        lambda: rk4_step_function(model, substeps))


def rk4_step_function(model: Model, substeps: int, name: str = "rk4_step") -> ca.Function:
    """``step(s, ju, k, h, p) -> sf``: ``substeps`` classical RK4 steps of the reduced
    closed loop's body states over one sample interval ``h`` (not cached, not compiled).

    Args:
        model: the control-oriented model.
        substeps: RK4 steps per sample interval.
        name: the Function's name.
    """
    f = body_vector_field(model)
    ns = f.size1_in(0)
    nj = f.size1_in(1)
    s = ca.SX.sym("s", ns)
    ju = ca.SX.sym("ju", nj * (2 * substeps + 1))
    k, h = ca.SX.sym("k"), ca.SX.sym("h")
    p = ca.SX.sym("p", model.n_p)
    jt = [k * ju[i * nj:(i + 1) * nj] for i in range(2 * substeps + 1)]
    dt = h / substeps
    se = s
    for m in range(substeps):
        se = rk4_body_step(f, se, jt[2 * m], jt[2 * m + 1], jt[2 * m + 2], p, dt)
    return ca.Function(name, [s, ju, k, h, p], [se], ["s", "ju", "k", "h", "p"], ["sf"])


def _output_function(model: Model) -> ca.Function:
    """``y(s, j, k, p) = [pdot_x, pdot_y, theta]`` from body states and unit joint motion."""
    _, R = joint_and_body_indices(model)
    nu = model.n_u
    s = ca.SX.sym("s", 2 * len(R))
    j = ca.SX.sym("j", 3 * nu)
    k = ca.SX.sym("k")
    p = ca.SX.sym("p", model.n_p)
    x = full_state(model, k * j[:nu], k * j[nu:2 * nu], s)
    out = model.outputs(x=x, u=ca.DM.zeros(nu), p=p)
    return ca.Function("fit_outputs", [s, j, k, p],
                       [ca.vertcat(out["cm_velocity"], out["heading"])],
                       ["s", "j", "k", "p"], ["y"])


def period_filter_matrix(n_samples: int, samples_per_period: int) -> np.ndarray:
    """Rows average a series over the period before each sample (trapezoidal rule);
    one row per sample from the end of the first period on.

    Args:
        n_samples: samples of the series.
        samples_per_period: samples per gait period (the window).
    """
    n = samples_per_period
    if n_samples <= n:
        raise ValueError(f"a run must be longer than one gait period to filter it "
                         f"({n_samples} samples, {n} per period)")
    w = np.ones(n + 1) / n
    w[0] = w[-1] = 0.5 / n
    A = np.zeros((n_samples - n, n_samples))
    for r in range(n_samples - n):
        A[r, r:r + n + 1] = w
    return A


# ----------------------------------------------------------------- the problem
@dataclass(frozen=True, eq=False)
class _RunArrays:
    """One run on the fit's grid: sample times ``t``, interval ``h``, unit joint
    motion at the RK4 stages (``ju``, one column per interval) and at the samples
    (``jn``), reference outputs ``Y`` (3, K) and one filter matrix per channel."""

    t: np.ndarray
    h: float
    ju: np.ndarray
    jn: np.ndarray
    Y: np.ndarray
    A: tuple


@dataclass(eq=False)
class CalibrationProblem:
    """The shooting problem for a set of runs; built by :func:`~.fit.fit`.

    Holds the symbolic NLP (:meth:`build`), the decision-vector layout
    (``layout``) and the Functions that the report uses for the cost and the
    sensitivities.
    """

    model: Model
    runs: list[GaitRun]
    layout: Parameterisation
    weights: FitWeights
    filter: str
    substeps: int
    samples_per_period: int
    _built: dict = field(default_factory=dict, repr=False)

    @property
    def theta_names(self) -> tuple[str, ...]:
        """Names of the entries of ``z``."""
        return self.layout.names

    def run_arrays(self, run: GaitRun) -> _RunArrays:
        """The grid, joint motion, reference and filters of one run (cached).

        Args:
            run: one of ``runs``.
        """
        key = ("arrays", run.spec.name)
        if key not in self._built:
            self._built[key] = self._make_run_arrays(run)
        return self._built[key]

    def _make_run_arrays(self, run: GaitRun) -> _RunArrays:
        spec = run.spec
        t = np.asarray(run.t, dtype=float)
        if t.size < 3:
            raise ValueError(f"gait {spec.name!r}: the run holds fewer than 3 samples")
        h = float(t[1] - t[0])
        if abs(t[0]) > 1e-12 or not np.allclose(np.diff(t), h, rtol=1e-9, atol=1e-12):
            raise ValueError(f"gait {spec.name!r}: the fit needs a uniform sample grid "
                             "starting at t = 0 (the rest state)")
        for z in spec.offset().breakpoints():
            if z < t[-1] and abs(z / h - round(z / h)) > 1e-6:
                raise ValueError(f"gait {spec.name!r}: the offset switches at t = {z} s, "
                                 f"between samples of the grid (dt = {h} s)")
        m = self.substeps
        stage = t[:-1, None] + h * np.arange(2 * m + 1)[None, :] / (2 * m)
        mid = np.repeat((t[:-1] + 0.5 * h)[:, None], 2 * m + 1, axis=1)
        gait = spec.gait()                       # multiplier 1 m/rad: alpha_co = alpha
        jm = joint_motion(gait, spec.controller, stage, self.model.n_links, segment_time=mid)
        ju = np.concatenate(jm, axis=-1)                       # (K-1, 2m+1, 3(N-1))
        jn = np.concatenate(joint_motion(gait, spec.controller, t, self.model.n_links),
                            axis=-1).T                         # (3(N-1), K)
        Y = np.vstack([run.cm_velocity.T, run.heading[None, :]])
        n = self.samples_per_period
        if self.filter == "none":
            A = (np.eye(t.size)[n:],) * 3
        else:
            Af = period_filter_matrix(t.size, n)
            Av = Af if self.filter == "all" else np.eye(t.size)[n:]
            A = (Av, Av, Af)
        return _RunArrays(t, h, ju.reshape(t.size - 1, -1).T, jn, Y, A)

    def local_functions(self, run: GaitRun):
        """SX step and output Functions of the local copy ``zl`` of ``z``.

        Every shooting interval gets its own copy of ``z`` (tied to ``z`` by linear
        constraints) so that the Hessian of the Lagrangian is block diagonal: with
        one shared ``z`` every node would be coupled to every other and the
        Hessian's colouring would need as many directions as there are nodes.

        Args:
            run: one of ``runs`` (runs with equal ``layout.run_key`` share them).
        """
        key = ("local", self.layout.run_key(run))
        if key in self._built:
            return self._built[key]
        step = _step_function(self.model, self.substeps)
        yfun = _output_function(self.model)
        ns, nju = step.size1_in(0), step.size1_in(1)
        s, ju, h = ca.SX.sym("s", ns), ca.SX.sym("ju", nju), ca.SX.sym("h")
        jn = ca.SX.sym("jn", yfun.size1_in(1))
        zl = ca.SX.sym("zl", self.layout.size)
        p, k = self.layout.run_values(zl, run)
        fs = ca.Function("step_local", [s, ju, zl, h], [step(s, ju, k, h, p)])
        fy = ca.Function("output_local", [s, jn, zl], [yfun(s, jn, k, p)])
        self._built[key] = (fs, fy)
        return fs, fy

    def build(self) -> dict:
        """The NLP: ``z``, node states and copies ``w``, constraints ``g``, residual
        ``r``, ``cost = |r|^2 / n_cols`` (``n_cols`` compared samples)."""
        if "nlp" in self._built:
            return self._built["nlp"]
        nz = self.layout.size
        z = ca.MX.sym("z", nz)
        ns = _step_function(self.model, self.substeps).size1_in(0)
        Wv = ca.DM(self.weights.vector())
        nodes, copies, cont, tie, resid, n_cols = [], [], [], [], [], 0
        for run in self.runs:
            a = self.run_arrays(run)
            K = a.t.size
            fs, fy = self.local_functions(run)
            W = ca.MX.sym(f"S_{len(nodes)}", ns, K - 1)
            Zc = ca.MX.sym(f"Z_{len(nodes)}", nz, K - 1)
            X = ca.horzcat(ca.DM.zeros(ns, 1), W)
            snext = fs.map(K - 1)(X[:, :-1], ca.DM(a.ju), Zc, a.h)
            cont.append(ca.vec(snext - W))
            tie.append(ca.vec(Zc - ca.repmat(z, 1, K - 1)))
            Ym = fy.map(K)(X, ca.DM(a.jn), ca.horzcat(Zc[:, 0], Zc))
            D = ca.mtimes(ca.diag(Wv), Ym - ca.DM(a.Y))
            E = ca.vertcat(*[ca.mtimes(D[c, :], sparse_matrix(a.A[c].T))
                             for c in range(3)])
            resid.append(ca.vec(E))
            nodes.append(W)
            copies.append(Zc)
            n_cols += a.A[0].shape[0]
        wv = ca.vertcat(*[ca.vec(W) for W in nodes], *[ca.vec(Zc) for Zc in copies])
        r = ca.vertcat(*resid)
        self._built["nlp"] = dict(z=z, w=wv, g=ca.vertcat(*cont, *tie), r=r,
                                  cost=ca.sumsqr(r) / n_cols, n_cols=n_cols)
        return self._built["nlp"]

    def simulate_nodes(self, zval) -> np.ndarray:
        """Node states (and the copies of ``z``) from forward RK4 runs at ``z``: the
        NLP's initial guess, feasible by construction.

        Args:
            zval: the decision vector ``z`` (numbers).
        """
        zval = np.asarray(zval, dtype=float).ravel()
        step = _step_function(self.model, self.substeps)
        ns = step.size1_in(0)
        parts, ties = [], []
        for run in self.runs:
            a = self.run_arrays(run)
            p, k = self.layout.run_values(zval, run)
            S = np.array(step.mapaccum(a.t.size - 1)(np.zeros(ns), ca.DM(a.ju), k, a.h, p))
            parts.append(S.ravel(order="F"))
            ties.append(np.tile(zval, a.t.size - 1))
        return np.concatenate(parts + ties) if parts else np.zeros(0)

    def trajectories(self, zval, wval) -> list[dict]:
        """Per run: t, fitted outputs y (3, K) and reference outputs (3, K).

        Args:
            zval: the decision vector ``z``.
            wval: node states and copies of ``z`` (as :meth:`simulate_nodes` lays them).
        """
        yfun = _output_function(self.model)
        ns = _step_function(self.model, self.substeps).size1_in(0)
        out, off = [], 0
        for run in self.runs:
            a = self.run_arrays(run)
            K = a.t.size
            S = np.hstack([np.zeros((ns, 1)),
                           np.asarray(wval[off:off + ns * (K - 1)]).reshape(ns, K - 1,
                                                                             order="F")])
            off += ns * (K - 1)
            p, k = self.layout.run_values(zval, run)
            y = np.array(yfun.map(K)(S, a.jn, k, p))
            out.append({"name": run.spec.name, "t": a.t, "y": y, "y_ref": a.Y, "states": S})
        return out

    def fixed_copy(self, coefficients: dict, amplitude_map,
                   exponents: dict | None = None) -> "CalibrationProblem":
        """The same runs with every coefficient and the map fixed to the given values.

        Args:
            coefficients: ``{name: value}`` (coefficients not given keep their values).
            amplitude_map: k [m/rad], a number or ``{pattern: k}``.
            exponents: ``{pattern: gamma}`` (default 1).
        """
        return CalibrationProblem(self.model, self.runs,
                                  self.layout.fixed(coefficients, amplitude_map, exponents),
                                  self.weights, self.filter, self.substeps,
                                  self.samples_per_period)

    def cost_at(self, coefficients: dict, amplitude_map, exponents: dict | None = None) -> float:
        """Training cost of the given coefficients and map (forward RK4 runs, no fit).

        Args:
            coefficients: ``{name: value}`` (coefficients not given keep their values).
            amplitude_map: k [m/rad], a number or ``{pattern: k}``.
            exponents: ``{pattern: gamma}`` (default 1).
        """
        prob = self.fixed_copy(coefficients, amplitude_map, exponents)
        b = prob.build()
        f = ca.Function("cost", [b["z"], b["w"]], [b["cost"]])
        return float(f(np.zeros(0), prob.simulate_nodes(np.zeros(0))))

    def sensitivity(self, zval, wval) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residual r, total sensitivity dr/dz) at a feasible point.

        The node states follow ``z`` through the continuity constraints
        ``c(w, z) = 0``: ``dr/dz = r_z - r_w c_w^{-1} c_z``. The residual is
        ``W A (y - y_ref)`` per sample, unnormalised (``cost = |r|^2 / n``).

        Args:
            zval: the decision vector ``z``.
            wval: node states and copies of ``z`` satisfying the constraints.
        """
        import scipy.sparse.linalg as spla

        d = self.derivatives()
        x = np.concatenate([np.asarray(zval, dtype=float).ravel(),
                            np.asarray(wval, dtype=float).ravel()])
        nz = self.layout.size
        _, jg = d.jac_g(x, np.zeros(0))
        r, jr = d.residual(x)
        jg, jr = _csc(jg), _csc(jr)
        gw = jg[:, nz:].tocsc()
        dw = np.asarray(spla.spsolve(gw, jg[:, :nz].toarray())).reshape(gw.shape[0], -1)
        J = jr[:, :nz].toarray() - jr[:, nz:] @ dw
        return np.array(r).ravel(), np.asarray(J)

    def derivatives(self):
        """The constraint Jacobian, Lagrangian Hessian (objective ``cost / 2``) and
        residual Jacobian assembled from compiled interval blocks
        (:class:`~.derivatives.ShootingDerivatives`, built once)."""
        if "derivatives" not in self._built:
            self._built["derivatives"] = ShootingDerivatives(self, scale=0.5)
        return self._built["derivatives"]


def _csc(m):
    """A CasADi matrix as a scipy CSC matrix (its structural nonzeros)."""
    import scipy.sparse as sp

    m = ca.DM(m)
    rows, cols = m.sparsity().get_triplet()
    return sp.csc_matrix((np.array(m.nonzeros()), (rows, cols)), shape=m.shape)
