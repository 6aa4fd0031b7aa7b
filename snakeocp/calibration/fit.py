"""Fit the control-oriented coefficients to reference runs by multiple shooting.

Problem. For the training gaits ``j`` of a :class:`~.data.CalibrationData`, find
log-coefficients ``z`` (``c = c_paper * exp(z)`` for each free coefficient of
``c_t, c_n, mu_n, lambda_1, lambda_2, lambda_3`` and, optionally, the amplitude
map ``k`` [m/rad]) that minimise

    cost = (1/n) sum_j sum_k | W A_j (y_j(t_k) - y_j^ref(t_k)) |^2

where ``y = [pdot_x, pdot_y, theta]`` are the CM velocities in the global frame
and the orientation, ``W = diag(1/sigma_v, 1/sigma_v, 1/sigma_theta)``, ``n``
the number of compared samples (all but the first gait period) and ``A_j``
acts per channel. With ``filter="heading"`` (the default) the orientation is
compared as its trailing average over one gait period and the velocities as
they are: the complex model's orientation is the mean link angle, which
oscillates at the gait frequency while eq. (40f) has no such oscillation for
lateral undulation, but the velocity oscillation is the sideways swing of the
CM, which both models have and which pins the amplitude map (with every
channel averaged, ``filter="all"``, the amplitude map and c_n, mu_n, lambda_2
are nearly interchangeable: small joint motion with large coefficients gives
the same mean motion). ``filter="none"`` compares everything as it is.

Transcription. Under the PD law (41) on the partially feedback-linearised
dynamics the joints follow ``phi_ddot = ubar`` whatever the fluid coefficients
are, so the joint motion is known in closed form (:func:`joint_motion`, linear
in the amplitude map ``k`` because the reference and the offset scale with it).
What the coefficients shape is the motion of the remaining states
``s = (theta, p_x, p_y, v_theta, v_t, v_n)``, whose accelerations solve the
rows of the model's own ``M vdot = b + B u`` that the actuators cannot reach
(:func:`body_vector_field`, built from ``model.mass_matrix``, ``model.bias``,
``model.input_matrix`` and ``model.kinematics``; the tests check it against
``snakeocp.simulate.closed_loop_functions(model, "acceleration")["xdot"]``).

Multiple shooting with one node per sample: ``s`` is integrated over each
sample interval by ``substeps`` classical Runge-Kutta steps, the node states
are decision variables tied by continuity constraints, the first node is the
rest state the reference runs start from. IPOPT solves the NLP with exact
first and second derivatives from CasADi.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._ipopt import IterateRecorder
from ..models import cached_model
from ..models.base import Model
from ..params import ControlOrientedParams
from .data import PAPER_AMPLITUDE_MAP, CalibrationData, GaitRun, per_pattern

#: the amplitude at which the amplitude map k is quoted: 13.9 deg, the paper's Figs. 5/6
ALPHA_REF = math.radians(13.9)

__all__ = ["fit", "DEFAULT_FREE", "FitWeights", "CalibrationResult", "CalibrationProblem",
           "COEFFICIENTS", "AMPLITUDE_MAP_MODES", "FILTERS", "body_vector_field", "joint_motion",
           "period_filter_matrix"]

COEFFICIENTS = ControlOrientedParams.COEFFICIENTS
AMPLITUDE_MAP_MODES = ("fixed", "shared", "per-pattern")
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


# ----------------------------------------------------------------- the closed loop
def _split_indices(model: Model):
    """(joint, rest) indices of q; the joint coordinates must be entries of q."""
    S = np.asarray(model.joint_selector)
    rows_ok = np.all(np.isin(S, (0.0, 1.0))) and np.all(S.sum(axis=1) == 1)
    joint = [int(np.flatnonzero(row)[0]) for row in S] if rows_ok else []
    if not rows_ok or len(set(joint)) != len(joint):
        raise ValueError(f"the {model.name} model's joint coordinates are not entries of its "
                         "state; the calibration transcription needs the control-oriented model")
    rest = [i for i in range(model.n_q) if i not in joint]
    return joint, rest


def _full_state(model: Model, phi, phid, s):
    """``x = [q; v]`` from the joint coordinates and velocities ``phi``, ``phid``
    and the non-joint states ``s = [q_r; v_r]``."""
    J, R = _split_indices(model)
    q, v = [None] * model.n_q, [None] * model.n_q
    for a, i in enumerate(J):
        q[i], v[i] = phi[a], phid[a]
    for a, i in enumerate(R):
        q[i], v[i] = s[a], s[len(R) + a]
    return ca.vertcat(*q, *v)


def body_vector_field(model: Model) -> ca.Function:
    """``sdot = f(s, j, p)``: the closed loop's non-joint states ``s = [q_r; v_r]``
    (for eq. (40): theta, p_x, p_y, v_theta, v_t, v_n) driven by the joint motion
    ``j = [phi; phi_dot; phi_ddot]``.

    Under eq. (41) the joints follow ``phi_ddot = ubar`` whatever the fluid does,
    so their motion is known in advance (:func:`joint_motion`); the remaining
    accelerations solve the rows ``N_B^T (M vdot - b) = 0`` of the model's own
    dynamics that the actuators cannot reach (``N_B^T B = 0``). Needs a constant
    input matrix ``B``, true for the control-oriented model.
    """
    key = ("calibration_body_field",)
    if key in model._cache:
        return model._cache[key]
    J, R = _split_indices(model)
    nu = model.n_u
    xs, ps = ca.SX.sym("x", model.n_x), ca.SX.sym("p", model.n_p)
    if ca.jacobian(model.input_matrix(xs, ps), ca.vertcat(xs, ps)).nnz() != 0:
        raise ValueError(f"the {model.name} model's input matrix depends on the state; "
                         "the calibration transcription needs a constant one")
    B = np.array(model.input_matrix(np.zeros(model.n_x), model.default_params))
    U, _, _ = np.linalg.svd(B)
    NB = ca.DM(U[:, np.linalg.matrix_rank(B):])            # left null space of B
    s = ca.SX.sym("s", 2 * len(R))
    j = ca.SX.sym("j", 3 * nu)
    phi, phid, phidd = j[:nu], j[nu:2 * nu], j[2 * nu:]
    x = _full_state(model, phi, phid, s)
    M, b = model.mass_matrix(x, ps), model.bias(x, ps)
    MR = ca.horzcat(*[M[:, i] for i in R])
    MJ = ca.horzcat(*[M[:, i] for i in J])
    w = ca.solve(NB.T @ MR, NB.T @ (b - MJ @ phidd))
    qdot = model.kinematics(x, ps)
    sdot = ca.vertcat(*[qdot[i] for i in R], w)
    f = ca.Function("body_vector_field", [s, j, ps], [sdot], ["s", "j", "p"], ["sdot"])
    model._cache[key] = f
    return f


def joint_motion(gait, controller, times, n_links: int, segment_time=None):
    """Joint motion ``(phi, phi_dot, phi_ddot)`` under eq. (41) from rest at t = 0.

    The tracking error ``e = phi^* - phi`` obeys ``e'' + k_d e' + k_p e = 0``; at a
    switch of the offset ``e`` jumps with ``phi^*`` and ``e'`` is continuous.
    ``times`` is any array of times >= 0; ``segment_time`` (same shape, default
    ``times``) says which offset segment each time belongs to (for the left limit
    at a switching time). Returns three arrays of shape ``times.shape + (N-1,)``.
    """
    times = np.asarray(times, dtype=float)
    seg_t = times if segment_time is None else np.asarray(segment_time, dtype=float)
    kp, kd = controller.kp, controller.kd
    Aerr = np.array([[0.0, 1.0], [-kp, -kd]])
    lam, V = np.linalg.eig(Aerr)
    use_eig = np.linalg.cond(V) < 1e6
    Vi = np.linalg.inv(V) if use_eig else None

    def propagate(tau, E0):          # tau (n,), E0 (2, N-1) -> (n, 2, N-1)
        if use_eig:
            Phi = np.einsum("ij,nj,jk->nik", V, np.exp(np.outer(tau, lam)), Vi).real
        else:
            from scipy.linalg import expm
            Phi = np.stack([expm(Aerr * tk) for tk in tau])
        return Phi @ E0

    tf = float(max(times.max(initial=0.0), seg_t.max(initial=0.0)))
    segments = gait.offset.segments(0.0, max(tf, 1e-9) + 1e-9)
    out_e = np.zeros(times.shape + (2, n_links - 1))
    ref0 = gait.reference(0.0, n_links)
    E = np.vstack([ref0[0][0], ref0[1][0]])         # e(0), e'(0) from rest
    prev_offset = segments[0][2]
    flat_t, flat_s = times.ravel(), seg_t.ravel()
    flat_e = out_e.reshape(-1, 2, n_links - 1)
    for idx, (ta, tb, off) in enumerate(segments):
        E = E + np.vstack([np.full(n_links - 1, off - prev_offset), np.zeros(n_links - 1)])
        last = idx == len(segments) - 1
        sel = (flat_s >= ta) & ((flat_s < tb) | last)
        if sel.any():
            flat_e[sel] = propagate(flat_t[sel] - ta, E)
        E = propagate(np.array([tb - ta]), E)[0]
        prev_offset = off
    # phi = phi^* - e with the reference of each time's own segment
    ref = gait.reference(flat_t, n_links, offset=gait.offset(flat_s)[:, None])
    e, ed = flat_e[:, 0, :], flat_e[:, 1, :]
    edd = -kd * ed - kp * e
    shape = times.shape + (n_links - 1,)
    return ((ref[0] - e).reshape(shape), (ref[1] - ed).reshape(shape),
            (ref[2] - edd).reshape(shape))


def _step_function(model: Model, substeps: int) -> ca.Function:
    """``step(s, ju, k, h, p)``: ``substeps`` RK4 steps of the body states over one
    sample interval ``h``; ``ju`` holds the unit-amplitude joint motion at the
    ``2 substeps + 1`` stage times, scaled by the amplitude map ``k``."""
    key = ("calibration_step", substeps)
    if key in model._cache:
        return model._cache[key]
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
        j0, j1, j2 = jt[2 * m], jt[2 * m + 1], jt[2 * m + 2]
        k1 = f(se, j0, p)
        k2 = f(se + dt / 2 * k1, j1, p)
        k3 = f(se + dt / 2 * k2, j1, p)
        k4 = f(se + dt * k3, j2, p)
        se = se + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    F = ca.Function("rk4_step", [s, ju, k, h, p], [se], ["s", "ju", "k", "h", "p"], ["sf"])
    model._cache[key] = F
    return F


def _output_function(model: Model) -> ca.Function:
    """``y(s, j, k, p) = [pdot_x, pdot_y, theta]`` from body states and unit joint motion."""
    _, R = _split_indices(model)
    nu = model.n_u
    s = ca.SX.sym("s", 2 * len(R))
    j = ca.SX.sym("j", 3 * nu)
    k = ca.SX.sym("k")
    p = ca.SX.sym("p", model.n_p)
    x = _full_state(model, k * j[:nu], k * j[nu:2 * nu], s)
    out = model.outputs(x, ca.DM.zeros(nu), p)
    return ca.Function("fit_outputs", [s, j, k, p], [ca.vertcat(out[1], out[2])],
                       ["s", "j", "k", "p"], ["y"])


def period_filter_matrix(n_samples: int, samples_per_period: int) -> np.ndarray:
    """Rows average a series over the period before each sample (trapezoidal rule);
    one row per sample from the end of the first period on."""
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
@dataclass(eq=False)
class CalibrationProblem:
    """The shooting problem for a set of runs; built by :func:`fit`.

    Holds the symbolic NLP, the map from decision variables to coefficients and
    the Functions that the report uses for the cost and the sensitivities.
    """

    model: Model
    runs: list[GaitRun]
    free: tuple[str, ...]
    values: dict                     # every coefficient's start (free) or fixed value
    amplitude_map: str
    amplitude_start: dict            # pattern -> k [m/rad]
    weights: FitWeights
    filter: str
    substeps: int
    samples_per_period: int
    base: ControlOrientedParams
    amplitude_power: bool = False
    exponent_start: dict | None = None   # pattern -> gamma (default 1)
    _built: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.exponent_start is None:
            self.exponent_start = {pat: 1.0 for pat in self._patterns()}

    # ---- decision variables of the coefficients
    @property
    def map_names(self) -> tuple[str, ...]:
        if self.amplitude_map == "shared":
            names = ("amplitude_map",)
        elif self.amplitude_map == "per-pattern":
            names = tuple(f"amplitude_map_{pat}" for pat in self._patterns())
        else:
            return ()
        if self.amplitude_power:
            names += tuple(n.replace("amplitude_map", "amplitude_exponent") for n in names)
        return names

    @property
    def theta_names(self) -> tuple[str, ...]:
        """Names of the entries of ``z`` (free log-coefficients, then log-maps)."""
        return tuple(self.free) + self.map_names

    def _patterns(self):
        return tuple(sorted({r.spec.pattern for r in self.runs}))

    def reference_scale(self, name: str) -> float:
        """z = log(value / scale): the paper's value for each coefficient."""
        if name.startswith("amplitude_map"):
            return PAPER_AMPLITUDE_MAP
        if name.startswith("amplitude_exponent"):
            return 1.0
        return getattr(ControlOrientedParams.paper(self.base.n_links), name)

    def z_from(self, coefficients: dict, amplitude_map: dict,
               exponents: dict | None = None) -> np.ndarray:
        """``z`` from coefficient values, the amplitude map ``{pattern: k}`` and the
        exponents ``{pattern: gamma}``."""
        exponents = exponents or self.exponent_start
        out = [math.log(coefficients[name] / self.reference_scale(name)) for name in self.free]
        for values, scale in ((amplitude_map, PAPER_AMPLITUDE_MAP), (exponents, 1.0)):
            if scale == 1.0 and not self.amplitude_power:
                break
            if self.amplitude_map == "shared":
                ks = {float(values[pat]) for pat in self._patterns()}
                if len(ks) != 1:
                    raise ValueError(f"a shared amplitude map needs one start value, got "
                                     f"{values}")
                out.append(math.log(ks.pop() / scale))
            elif self.amplitude_map == "per-pattern":
                out += [math.log(float(values[pat]) / scale) for pat in self._patterns()]
        return np.array(out, dtype=float)

    def decode(self, z) -> tuple[dict, dict]:
        """(coefficients, amplitude map per pattern) from ``z`` (see :meth:`exponents`)."""
        z = np.asarray(z, dtype=float).ravel()
        coeffs = dict(self.values)
        for i, name in enumerate(self.free):
            coeffs[name] = self.reference_scale(name) * math.exp(z[i])
        kmap = dict(self.amplitude_start)
        j = len(self.free)
        if self.amplitude_map == "shared":
            kmap = {pat: PAPER_AMPLITUDE_MAP * math.exp(z[j]) for pat in kmap}
        elif self.amplitude_map == "per-pattern":
            for i, pat in enumerate(self._patterns()):
                kmap[pat] = PAPER_AMPLITUDE_MAP * math.exp(z[j + i])
        return coeffs, kmap

    def exponents(self, z) -> dict:
        """The amplitude exponents gamma per pattern from ``z``."""
        z = np.asarray(z, dtype=float).ravel()
        if not self.amplitude_power or self.amplitude_map == "fixed":
            return dict(self.exponent_start)
        j = len(self.free) + len(self.map_names) // 2
        if self.amplitude_map == "shared":
            return {pat: math.exp(z[j]) for pat in self._patterns()}
        return {pat: math.exp(z[j + i]) for i, pat in enumerate(self._patterns())}

    def multiplier(self, run: GaitRun, kmap: dict, gmap: dict | None = None):
        """Joint-displacement amplitude per rad of ``run``'s alpha:
        ``k (alpha / alpha_ref)^(gamma - 1)``, alpha_ref = 13.9 deg."""
        gmap = gmap or self.exponent_start
        pat = run.spec.pattern
        ratio = math.log(run.spec.amplitude / ALPHA_REF)
        return kmap[pat] * ca.exp((gmap[pat] - 1) * ratio) if isinstance(
            kmap[pat], (ca.SX, ca.MX)) or isinstance(gmap[pat], (ca.SX, ca.MX)) else (
            kmap[pat] * math.exp((gmap[pat] - 1) * ratio))

    def _p_sym(self, z):
        """Symbolic model parameter vector and per-pattern k from symbolic z."""
        entries, j = [], 0
        for name in ControlOrientedParams.SYMBOLS:
            if name in self.free:
                i = self.free.index(name)
                entries.append(self.reference_scale(name) * ca.exp(z[i]))
            elif name in self.values:
                entries.append(self.values[name])
            else:
                entries.append(getattr(self.base, name))
        nf = len(self.free)
        if self.amplitude_map == "shared":
            k = {pat: PAPER_AMPLITUDE_MAP * ca.exp(z[nf]) for pat in self._patterns()}
        elif self.amplitude_map == "per-pattern":
            k = {pat: PAPER_AMPLITUDE_MAP * ca.exp(z[nf + i])
                 for i, pat in enumerate(self._patterns())}
        else:
            k = {pat: self.amplitude_start[pat] for pat in self._patterns()}
        gam = dict(self.exponent_start)
        if self.amplitude_power and self.amplitude_map != "fixed":
            j = nf + len(self.map_names) // 2
            if self.amplitude_map == "shared":
                gam = {pat: ca.exp(z[j]) for pat in self._patterns()}
            else:
                gam = {pat: ca.exp(z[j + i]) for i, pat in enumerate(self._patterns())}
        return ca.vertcat(*entries), k, gam

    # ---- the NLP
    def _gait_arrays(self, run: GaitRun):
        """Sample grid, unit joint motion per step and at the samples, reference
        outputs and the filter matrix of one run (cached)."""
        key = ("arrays", run.spec.name)
        if key in self._built:
            return self._built[key]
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
        gait = spec.gait()                       # k = 1 m/rad: alpha_co = alpha
        jm = joint_motion(gait, spec.controller, stage, self.model.n_links, segment_time=mid)
        ju = np.concatenate(jm, axis=-1)                       # (K-1, 2m+1, 3(N-1))
        ju_steps = ju.reshape(t.size - 1, -1).T                # stage-major columns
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
        self._built[key] = (t, h, ju_steps, jn, Y, A)
        return self._built[key]

    def _local_functions(self, run: GaitRun):
        """SX step and output Functions of the local copy ``zl`` of ``z``.

        Every shooting interval gets its own copy of ``z`` (tied to ``z`` by linear
        constraints) so that the Hessian of the Lagrangian is block diagonal: with
        one shared ``z`` every node would be coupled to every other and the
        Hessian's colouring would need as many directions as there are nodes.
        """
        key = ("local", run.spec.pattern, run.spec.amplitude)
        if key in self._built:
            return self._built[key]
        step = _step_function(self.model, self.substeps)
        yfun = _output_function(self.model)
        ns, nju = step.size1_in(0), step.size1_in(1)
        nz = len(self.theta_names)
        s, ju, h = ca.SX.sym("s", ns), ca.SX.sym("ju", nju), ca.SX.sym("h")
        jn = ca.SX.sym("jn", yfun.size1_in(1))
        zl = ca.SX.sym("zl", nz)
        p, kmap, gmap = self._p_sym(zl)
        k = self.multiplier(run, kmap, gmap)
        fs = ca.Function("step_local", [s, ju, zl, h], [step(s, ju, k, h, p)])
        fy = ca.Function("output_local", [s, jn, zl], [yfun(s, jn, k, p)])
        self._built[key] = (fs, fy)
        return fs, fy

    def build(self):
        if "nlp" in self._built:
            return self._built["nlp"]
        model = self.model
        nz = len(self.theta_names)
        z = ca.MX.sym("z", nz)
        ns = _step_function(model, self.substeps).size1_in(0)
        Wv = ca.DM(self.weights.vector())
        nodes, copies, cont, tie, resid, n_cols = [], [], [], [], [], 0
        for run in self.runs:
            t, h, ju, jn, Y, A = self._gait_arrays(run)
            K = t.size
            fs, fy = self._local_functions(run)
            W = ca.MX.sym(f"S_{len(nodes)}", ns, K - 1)
            Zc = ca.MX.sym(f"Z_{len(nodes)}", nz, K - 1)
            X = ca.horzcat(ca.DM.zeros(ns, 1), W)
            snext = fs.map(K - 1)(X[:, :-1], ca.DM(ju), Zc, h)
            cont.append(ca.vec(snext - W))
            tie.append(ca.vec(Zc - ca.repmat(z, 1, K - 1)))
            Ym = fy.map(K)(X, ca.DM(jn), ca.horzcat(Zc[:, 0], Zc))
            D = ca.mtimes(ca.diag(Wv), Ym - ca.DM(Y))
            E = ca.vertcat(*[ca.mtimes(D[c, :], ca.sparsify(ca.DM(A[c].T))) for c in range(3)])
            resid.append(ca.vec(E))
            nodes.append(W)
            copies.append(Zc)
            n_cols += A[0].shape[0]
        wv = ca.vertcat(*[ca.vec(W) for W in nodes], *[ca.vec(Zc) for Zc in copies])
        g = ca.vertcat(*cont, *tie)
        r = ca.vertcat(*resid)
        cost = ca.sumsqr(r) / n_cols
        self._built["nlp"] = dict(z=z, w=wv, g=g, r=r, cost=cost, n_cols=n_cols)
        return self._built["nlp"]

    def simulate_nodes(self, zval) -> np.ndarray:
        """Node states (and the copies of ``z``) from forward RK4 runs at ``z``: the
        NLP's initial guess, feasible by construction."""
        zval = np.asarray(zval, dtype=float).ravel()
        coeffs, kmap = self.decode(zval)
        p = self.base.replace(**coeffs).vector()
        step = _step_function(self.model, self.substeps)
        ns = step.size1_in(0)
        parts, ties = [], []
        for run in self.runs:
            t, h, ju, _, _, _ = self._gait_arrays(run)
            sim = step.mapaccum(t.size - 1)
            S = np.array(sim(np.zeros(ns), ca.DM(ju),
                             self.multiplier(run, kmap, self.exponents(zval)), h, p))
            parts.append(S.ravel(order="F"))
            ties.append(np.tile(zval, t.size - 1))
        return np.concatenate(parts + ties) if parts else np.zeros(0)

    def trajectories(self, zval, wval) -> list[dict]:
        """Per run: t, fitted outputs y (3, K) and reference outputs (3, K)."""
        coeffs, kmap = self.decode(zval)
        p = self.base.replace(**coeffs).vector()
        yfun = _output_function(self.model)
        ns = _step_function(self.model, self.substeps).size1_in(0)
        out, off = [], 0
        for run in self.runs:
            t, h, ju, jn, Y, A = self._gait_arrays(run)
            K = t.size
            S = np.hstack([np.zeros((ns, 1)),
                           np.asarray(wval[off:off + ns * (K - 1)]).reshape(ns, K - 1,
                                                                             order="F")])
            off += ns * (K - 1)
            y = np.array(yfun.map(K)(S, jn, self.multiplier(run, kmap, self.exponents(zval)),
                                     p))
            out.append({"name": run.spec.name, "t": t, "y": y, "y_ref": Y, "states": S})
        return out

    def fixed_copy(self, coefficients: dict, amplitude_map,
                   exponents: dict | None = None) -> "CalibrationProblem":
        """The same runs with every coefficient and the map fixed to the given values."""
        return CalibrationProblem(self.model, self.runs, (), {**self.values, **coefficients},
                                  "fixed", {pat: per_pattern(amplitude_map, pat)
                                            for pat in self._patterns()},
                                  self.weights, self.filter, self.substeps,
                                  self.samples_per_period, self.base, False,
                                  dict(exponents) if exponents else None)

    def cost_at(self, coefficients: dict, amplitude_map, exponents: dict | None = None) -> float:
        """Training cost of the given coefficients and map (forward RK4 runs, no fit)."""
        prob = self.fixed_copy(coefficients, amplitude_map, exponents)
        b = prob.build()
        f = ca.Function("cost", [b["z"], b["w"]], [b["cost"]])
        return float(f(np.zeros(0), prob.simulate_nodes(np.zeros(0))))

    def sensitivity(self, zval, wval) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residual r, total sensitivity dr/dz) at a feasible point.

        The node states follow ``z`` through the continuity constraints
        ``c(w, z) = 0``: ``dr/dz = r_z - r_w c_w^{-1} c_z``. The residual is
        ``W A (y - y_ref)`` per sample, unnormalised (``cost = |r|^2 / n``).
        """
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        b = self.build()
        fn = ca.Function("sens", [b["z"], b["w"]],
                         [b["r"], ca.jacobian(b["g"], b["w"]), ca.jacobian(b["g"], b["z"]),
                          ca.jacobian(b["r"], b["w"]), ca.jacobian(b["r"], b["z"])])
        r, gw, gz, rw, rz = fn(zval, wval)

        def csc(m):
            m = ca.DM(m)
            rows, cols = m.sparsity().get_triplet()
            return sp.csc_matrix((np.array(m.nonzeros()), (rows, cols)), shape=m.shape)

        dw = spla.spsolve(csc(gw), csc(gz).toarray())
        dw = np.asarray(dw).reshape(csc(gw).shape[0], -1)
        J = np.array(ca.DM(rz)) - csc(rw) @ dw
        return np.array(r).ravel(), np.asarray(J)


# ----------------------------------------------------------------- the result
@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """The outcome of :func:`fit`.

    Attributes:
        coefficients: c_t, c_n, mu_n, lambda_1, lambda_2, lambda_3 (free fitted,
            the others as fixed).
        amplitude_map: joint-displacement amplitude per joint-angle amplitude at
            alpha_ref = 13.9 deg, per pattern [m/rad].
        amplitude_exponent: gamma per pattern: the control-oriented amplitude is
            ``k alpha_ref (alpha/alpha_ref)^gamma`` (gamma = 1: a linear map).
        free: the names of the fitted quantities (coefficients and maps).
        success: IPOPT converged.
        status: IPOPT's return status, in words.
        iterations: IPOPT iterations.
        cost: training cost at the returned coefficients (mean weighted squared
            error per sample, dimensionless).
        start_cost: training cost at the start.
        z: log(value / paper value) of the free quantities.
        wall_time: seconds.
        kept: ``"solution"`` or a sentence saying which iterate was kept.
        problem: the :class:`CalibrationProblem` (for costs and sensitivities).
        nodes: the node states of the kept iterate.
        settings: the options the fit ran with.
    """

    coefficients: dict
    amplitude_map: dict
    amplitude_exponent: dict
    free: tuple[str, ...]
    success: bool
    status: str
    iterations: int
    cost: float
    start_cost: float
    z: np.ndarray
    wall_time: float
    kept: str
    problem: CalibrationProblem
    nodes: np.ndarray
    settings: dict

    @property
    def at_bound(self) -> list[str]:
        """The fitted quantities that ended on their bound (a factor ``bound_factor``
        from the paper's value): the data push them further than allowed."""
        lim = math.log(self.settings.get("bound_factor", 30.0))
        return [n for n, zi in zip(self.free, self.z) if abs(abs(zi) - lim) < 1e-5]

    def params(self) -> ControlOrientedParams:
        return self.problem.base.replace(**self.coefficients)

    def amplitude_map_value(self):
        """One number when the map is shared (or all patterns agree), else the dict."""
        vals = set(round(v, 15) for v in self.amplitude_map.values())
        if len(vals) == 1:
            return next(iter(self.amplitude_map.values()))
        return dict(self.amplitude_map)


def _check_values(values: dict, what: str) -> dict:
    out = {}
    for name, v in values.items():
        if name not in COEFFICIENTS:
            raise ValueError(f"unknown coefficient {name!r}; allowed: {list(COEFFICIENTS)}")
        v = float(v)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"coefficient {name} {what} must be a finite number > 0 (the fit "
                             f"keeps every coefficient positive), got {v!r}")
        out[name] = v
    return out


#: the coefficients fitted by default: eq. (40f) reads
#: ``(1 + lambda_3) thetadd + lambda_1 thetad = lambda_2/(N-1) v_t ebar^T phi`` and
#: theta feeds back into nothing else, so only ``lambda_1/(1+lambda_3)`` and
#: ``lambda_2/(1+lambda_3)`` can be identified from any motion: lambda_3 is kept
#: at its start value unless asked for
DEFAULT_FREE = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2")


def fit(data: CalibrationData, *, free=DEFAULT_FREE, start=None, fixed=None,
        amplitude_map: str = "shared", amplitude_map_start=None,
        amplitude_power: bool = False, gaits=None,
        weights: FitWeights | None = None, filter: str = "heading", substeps: int = 2,
        max_iter: int = 200, tol: float = 1e-10, hessian: str = "exact",
        bound_factor: float = 30.0,
        verbose: bool = False,
        ipopt_options: dict | None = None) -> CalibrationResult:
    """Fit the control-oriented coefficients to ``data``'s training runs.

    Args:
        data: reference runs (:class:`~.data.CalibrationData`).
        free: the coefficients to fit (a subset of :data:`COEFFICIENTS`; default
            :data:`DEFAULT_FREE`, all but lambda_3, which eq. (40f) cannot
            separate from lambda_1 and lambda_2).
        start: start values (a dict or :class:`ControlOrientedParams`; default the
            paper's); for coefficients not in ``free`` these are the fixed values.
        fixed: ``{name: value}`` fixed coefficients (removed from ``free``); values
            must be > 0.
        amplitude_map: ``"shared"`` (one k for all gaits, fitted), ``"per-pattern"``
            (one k per pattern, fitted) or ``"fixed"`` (k = ``amplitude_map_start``).
        amplitude_map_start: start (or fixed) value of k [m/rad], a number or
            ``{pattern: k}`` (default 0.043 m / 13.9 deg, the paper's pairing).
        amplitude_power: also fit an exponent gamma (per map): the amplitude is
            ``k alpha_ref (alpha/alpha_ref)^gamma`` with alpha_ref = 13.9 deg
            (default False: gamma = 1, a linear map).
        gaits: names of the runs to fit (default every ``train`` run).
        weights: residual scales (:class:`FitWeights`).
        filter: ``"heading"`` (period-mean orientation, velocities as they are;
            default), ``"all"`` (period means of every channel) or ``"none"``.
        substeps: RK4 steps per sample interval (>= 1).
        max_iter, tol: IPOPT iteration limit and tolerance.
        hessian: ``"exact"`` (default: the exact Hessian of the Lagrangian) or
            ``"gauss-newton"`` (``J_r^T J_r`` from the exact residual Jacobian; cheap
            per iteration but, without the continuity constraints' curvature,
            IPOPT's steps from a poor start go astray).
        bound_factor: every fitted quantity stays within this factor of the
            paper's value (> 1; a value on a bound is reported).
        verbose: print IPOPT's log (on stdout; keep off with ``--json``).
        ipopt_options: further IPOPT options, passed through.
    """
    if not isinstance(data, CalibrationData):
        raise ValueError("data must be a CalibrationData (see generate_data or from_netcdf)")
    runs = data.select("train") if gaits is None else data.select(None, gaits)
    if not runs:
        raise ValueError("the gait set to fit is empty: the data hold no training gaits"
                         if gaits is None else "the gait set to fit is empty (gaits=[])")
    for r in runs:
        r.check_finite()
    if amplitude_map not in AMPLITUDE_MAP_MODES:
        raise ValueError(f"amplitude_map must be one of {AMPLITUDE_MAP_MODES}, "
                         f"got {amplitude_map!r}")
    if filter not in FILTERS:
        raise ValueError(f"filter must be one of {FILTERS}, got {filter!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if not (math.isfinite(bound_factor) and bound_factor > 1):
        raise ValueError(f"bound_factor must be > 1, got {bound_factor!r}")
    if hessian not in ("gauss-newton", "exact"):
        raise ValueError(f"hessian must be 'gauss-newton' or 'exact', got {hessian!r}")
    if int(max_iter) != max_iter or max_iter < 0:
        raise ValueError(f"max_iter must be an integer >= 0, got {max_iter!r}")
    weights = weights or FitWeights()
    base = ControlOrientedParams.paper(data.n_links)
    free = tuple(free)
    for name in free:
        if name not in COEFFICIENTS:
            raise ValueError(f"unknown free coefficient {name!r}; allowed: {list(COEFFICIENTS)}")
    if start is None:
        start_vals = base.coefficients()
    elif isinstance(start, ControlOrientedParams):
        start_vals = start.coefficients()
    else:
        start_vals = {**base.coefficients(), **dict(start)}
    values = _check_values(start_vals, "start value")
    if fixed:
        values.update(_check_values(dict(fixed), "fixed value"))
        free = tuple(n for n in free if n not in fixed)
    patterns = sorted({r.spec.pattern for r in runs})
    kstart = {pat: per_pattern(amplitude_map_start, pat, PAPER_AMPLITUDE_MAP)
              for pat in patterns}
    for pat, k in kstart.items():
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"amplitude_map_start for {pat} must be > 0 m/rad, got {k!r}")
    if not free and amplitude_map == "fixed":
        raise ValueError("nothing to fit: every coefficient is fixed and amplitude_map='fixed'")

    model = cached_model("control-oriented", data.n_links)
    if amplitude_power and amplitude_map == "fixed":
        raise ValueError("amplitude_power needs a fitted amplitude map ('shared' or "
                         "'per-pattern')")
    problem = CalibrationProblem(model, runs, free, values, amplitude_map, kstart, weights,
                                 filter, int(substeps), data.samples_per_period, base,
                                 bool(amplitude_power))
    wall0 = time.perf_counter()
    b = problem.build()
    z0 = problem.z_from(values, kstart)
    w0 = problem.simulate_nodes(z0)
    if not np.all(np.isfinite(w0)) or np.max(np.abs(w0), initial=0.0) > 1e6:
        raise ValueError("the control-oriented model diverges at the start coefficients; "
                         "start closer to a physical value")
    nz, nw = z0.size, w0.size
    xvar = ca.vertcat(b["z"], b["w"])
    nlp = {"x": xvar, "f": 0.5 * b["cost"], "g": b["g"]}
    recorder = IterateRecorder(nz + nw, b["g"].shape[0], feas_tol=1e-6,
                               name="calibration_iterates")
    opts = {"ipopt.max_iter": int(max_iter), "ipopt.tol": tol,
            "ipopt.print_level": 5 if verbose else 0, "print_time": verbose,
            "ipopt.sb": "yes", "iteration_callback": recorder,
            "ipopt.mu_strategy": "adaptive"}
    for k, v in (ipopt_options or {}).items():
        opts[k if k.startswith("ipopt.") else f"ipopt.{k}"] = v
    if hessian == "gauss-newton":
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", b["g"].shape[0])
        Jr = ca.jacobian(b["r"], xvar)
        H = ca.triu(lam_f * ca.mtimes(Jr.T, Jr) / b["n_cols"])
        opts["hess_lag"] = ca.Function("nlp_hess_l", [xvar, ca.MX.sym("p", 0), lam_f, lam_g],
                                       [H], ["x", "p", "lam_f", "lam_g"],
                                       ["triu_hess_gamma_x_x"])
    solver = ca.nlpsol("calibration", "ipopt", nlp, opts)
    bound = math.log(bound_factor)
    lbx = np.concatenate([np.full(nz, -bound), np.full(nw, -np.inf)])
    ubx = np.concatenate([np.full(nz, bound), np.full(nw, np.inf)])
    cost_fn = ca.Function("c", [xvar], [b["cost"]])
    start_cost = float(cost_fn(np.concatenate([z0, w0])))
    try:
        sol = solver(x0=np.concatenate([z0, w0]), lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        xs = np.array(sol["x"]).ravel()
        error = None
    except RuntimeError as err:                      # evaluation errors inside IPOPT
        xs, error = None, str(err).strip().splitlines()[-1]
    stats = solver.stats()
    success = bool(stats.get("success", False)) and error is None
    status = str(stats.get("return_status", "unknown"))
    if error:
        status = f"{status}: {error}"
    if success:
        kept = "solution"
    elif recorder.best is not None:
        xs = recorder.best[1]
        kept = ("best iterate: the lowest cost among the iterates that satisfy the "
                "model equations to 1e-6")
    elif xs is None and recorder.last is not None:
        xs = recorder.last[1]
        kept = "last iterate (no iterate satisfied the model equations to 1e-6)"
    elif xs is None:
        xs = np.concatenate([z0, w0])
        kept = "start (IPOPT returned no iterate)"
    else:
        kept = "last iterate (no iterate satisfied the model equations to 1e-6)"
    zs, ws = xs[:nz], xs[nz:]
    coeffs, kmap = problem.decode(zs)
    cost = float(cost_fn(xs))
    settings = {"free": list(problem.theta_names), "fixed": {n: values[n] for n in COEFFICIENTS
                                                              if n not in free},
                "amplitude_map_mode": amplitude_map, "gaits": [r.spec.name for r in runs],
                "weights": {"velocity": weights.velocity, "heading": weights.heading},
                "filter": filter, "substeps": int(substeps), "hessian": hessian,
                "bound_factor": float(bound_factor),
                "samples_per_period": data.samples_per_period, "max_iter": int(max_iter),
                "tol": tol, "n_variables": int(nz + nw), "n_constraints": int(b["g"].shape[0])}
    return CalibrationResult(coeffs, kmap, problem.exponents(zs), problem.theta_names,
                             success, status,
                             int(stats.get("iter_count", recorder.count)), cost, start_cost,
                             zs, time.perf_counter() - wall0, kept, problem, ws, settings)
