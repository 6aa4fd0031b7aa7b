"""Section III of the paper, measured on the complex model.

* :func:`force_maps`: the mappings ``F_xy^a(theta)`` and ``F_xy^d(theta)`` of
  eq. (2) (Fig. 1), read off the complex model's own fluid-force function as
  exact Jacobians (``F^a = -df/d(link acceleration)``,
  ``F^d = -df/d(link velocity)``), not re-typed from the paper.
* :func:`propulsion_decomposition`: the four terms of eq. (4) for every link
  along a trajectory, in the frame whose x axis is the mean direction of motion.
* ``check_property_*`` / ``check_proposition_*``: each returns a
  :class:`Check` (``holds`` and the measured numbers), so that tests can assert
  that a property holds for the model and fails for a deliberately wrong one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..gaits import Gait, JointPD
from ..models.base import Model
from ..models.complex import link_fluid_forces
from ..closedloop import closed_loop_functions, gait_parameter_matrix
from ..simulate import simulate
from ..trajectory import Trajectory

__all__ = ["Check", "force_maps", "propulsion_decomposition", "link_kinematics",
           "check_property_1", "check_property_2", "check_property_3", "check_property_4",
           "check_property_2_map", "turning_study", "check_proposition_1",
           "link_separation", "check_proposition_2", "motion_frame_angle"]


@dataclass
class Check:
    """Outcome of a property check: ``holds`` and the numbers behind it."""

    name: str
    holds: bool
    measured: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.holds)


# ---------------------------------------------------------------------------
# Fig. 1: force maps from the model's fluid-force function

def _force_jacobians():
    th = ca.SX.sym("theta")
    vel = ca.SX.sym("vel", 2)
    acc = ca.SX.sym("acc", 2)
    c = ca.SX.sym("c", 3)            # c_t, c_n, mu_n
    coeffs = dict(c_t=c[0], c_n=c[1], mu_n=c[2], c_t2=0, c_n2=0, V_x=0, V_y=0)
    fx, fy = link_fluid_forces(th, 0, vel[0], vel[1], acc[0], acc[1], coeffs)[:2]
    f = ca.vertcat(fx, fy)
    return ca.Function("fluid_jacobians", [th, c], [-ca.jacobian(f, acc), -ca.jacobian(f, vel)],
                       ["theta", "c"], ["F_a", "F_d"])


_FJ = None


def force_maps(theta, c_t: float, c_n: float, mu_n: float) -> dict:
    """``F_x^a, F_xy^a, F_y^a, F_x^d, F_xy^d, F_y^d`` of eq. (2) at link angles
    ``theta`` [rad], from the complex model's fluid force (1).

    Args:
        theta: link angles [rad].
        c_t, c_n, mu_n: tangential and normal drag [N s/m] and normal added mass [kg].
    """
    global _FJ
    if _FJ is None:
        _FJ = _force_jacobians()
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    k = theta.size
    Fa, Fd = _FJ.map(k)(theta[None, :], np.tile([[c_t], [c_n], [mu_n]], (1, k)))
    out = {}
    for name, F in (("a", Fa), ("d", Fd)):
        F = np.array(F).reshape(2, k, 2)      # the mapped 2x2 blocks side by side
        out[f"F_{name}_x"] = F[0, :, 0]
        out[f"F_{name}_xy"] = F[0, :, 1]
        out[f"F_{name}_y"] = F[1, :, 1]
    return out


def check_property_2_map(c_t: float, c_n: float, mu_n: float, n: int = 721) -> Check:
    """Fig. 1 signs: for 0 < theta < 90 deg, F_xy^a < 0 and F_xy^d < 0 (and > 0 for
    theta < 0), so ``-F_xy y_ddot`` and ``-F_xy y_dot`` push forward exactly when
    sgn(theta) = sgn(y_ddot), sgn(y_dot).

    Args:
        c_t, c_n, mu_n: the fluid coefficients.
        n: number of angles on [-90, 90] deg.
    """
    th = np.linspace(-math.pi / 2, math.pi / 2, n)[1:-1]
    th = th[np.abs(th) > 1e-9]
    m = force_maps(th, c_t, c_n, mu_n)
    s = np.sign(th)
    ok_a = bool(np.all(s * m["F_a_xy"] < 0))
    ok_d = bool(np.all(s * m["F_d_xy"] < 0))
    return Check("property 2 (force maps)", ok_a and ok_d,
                 {"added_mass_sign_ok": ok_a, "drag_sign_ok": ok_d,
                  "max_sgn_theta_F_a_xy": float(np.max(s * m["F_a_xy"])),
                  "max_sgn_theta_F_d_xy": float(np.max(s * m["F_d_xy"]))})


def check_property_3(c_t: float, c_n: float, mu_n: float, n: int = 3601) -> Check:
    """|F_xy^a| and |F_xy^d| grow with |theta| for |theta| < 45 deg and peak at 45 deg.

    Args:
        c_t, c_n, mu_n: the fluid coefficients.
        n: number of angles on [0, 90] deg.
    """
    th = np.linspace(0.0, math.pi / 2, n)
    m = force_maps(th, c_t, c_n, mu_n)
    res = {}
    ok = True
    for key in ("F_a_xy", "F_d_xy"):
        mag = np.abs(m[key])
        below = th < math.pi / 4
        inc = bool(np.all(np.diff(mag[below]) > 0))
        peak = math.degrees(th[int(np.argmax(mag))])
        res[f"{key}_increasing_below_45deg"] = inc
        res[f"{key}_peak_deg"] = peak
        ok &= inc and abs(peak - 45.0) < 0.1
    return Check("property 3", ok, res)


# ---------------------------------------------------------------------------
# link motion along a trajectory and the terms of eq. (4)

def _link_function(model: Model):
    return model.cached(("link_kinematics",), lambda: _build_link_function(model))


def _build_link_function(model: Model):
    x = ca.SX.sym("x", model.n_x)
    vdot = ca.SX.sym("vdot", model.n_q)
    p = ca.SX.sym("p", model.n_p)
    u0 = ca.DM.zeros(model.n_u)
    outs = model.output_dict(x, u0, p)
    X, Y = outs["link_x"], outs["link_y"]
    xdot = ca.vertcat(model.kinematics(x, p), vdot)
    Xd, Yd = ca.jtimes(X, x, xdot), ca.jtimes(Y, x, xdot)
    Xdd, Ydd = ca.jtimes(Xd, x, xdot), ca.jtimes(Yd, x, xdot)
    theta = outs["link_angles"]
    pdd = ca.jtimes(outs["cm_velocity"], x, xdot)          # CM acceleration, world frame
    return ca.Function("link_kinematics", [x, vdot, p], [X, Y, Xd, Yd, Xdd, Ydd, theta, pdd],
                       ["x", "vdot", "p"],
                       ["X", "Y", "Xd", "Yd", "Xdd", "Ydd", "theta", "pdd"])


def motion_frame_angle(traj: Trajectory, window) -> float:
    """Direction [rad] of the mean CM velocity over ``window``.

    Args:
        traj: the trajectory.
        window: ``(t_start, t_end)`` [s].
    """
    m = traj.window_mask(window)
    v = traj.cm_velocity[m].mean(axis=0)
    return math.atan2(v[1], v[0])


def link_kinematics(model: Model, traj: Trajectory, window, controller: JointPD | None = None,
                    gait: Gait | None = None) -> dict:
    """Link angles, velocities and accelerations in the frame of the mean direction
    of motion over ``window`` (x axis forward), each (K, N); also ``pdd_x`` the CM
    acceleration along that axis (K,).

    Args:
        model: the model that made ``traj``.
        traj: the trajectory.
        window: ``(t_start, t_end)`` [s].
        controller: the joint PD (default: the one in ``traj.settings``).
        gait: the gait (default: the one in ``traj.settings``).
    """
    controller = controller or JointPD(**{k: traj.settings["controller"][k]
                                          for k in ("kp", "kd", "kind")})
    if gait is None:
        gait = Gait.from_dict(traj.settings["gait"])
    m = traj.window_mask(window)
    t, x, p = traj.t[m], traj.x[m], traj.params
    k = t.size
    vdu = closed_loop_functions(model, controller.kind)["vdot_u"].map(k)
    G = gait_parameter_matrix(gait, controller, model.n_links, t)
    P = np.tile(p[:, None], (1, k))
    vdot = np.array(vdu(t=t[None, :], x=x.T, g=G, p=P)["vdot"])
    res = {key: np.array(val).T
           for key, val in _link_function(model).map(k)(x=x.T, vdot=vdot, p=P).items()}
    X, Y, Xd, Yd, Xdd, Ydd = (res[key] for key in ("X", "Y", "Xd", "Yd", "Xdd", "Ydd"))
    th, pdd = res["theta"], res["pdd"]
    chi = motion_frame_angle(traj, window)
    c, s = math.cos(chi), math.sin(chi)

    def rot(a, b):
        return c * a + s * b, -s * a + c * b

    xd, yd = rot(Xd, Yd)
    xdd, ydd = rot(Xdd, Ydd)
    xr, yr = rot(X, Y)
    pdd_x, _ = rot(pdd[:, 0], pdd[:, 1])
    return {"t": t, "theta": th - chi, "x": xr, "y": yr, "xd": xd, "yd": yd,
            "xdd": xdd, "ydd": ydd, "pdd_x": np.asarray(pdd_x), "frame_angle": chi}


def propulsion_decomposition(model: Model, traj: Trajectory, window) -> dict:
    """The four terms of eq. (4) per link and sample, (K, N) each:
    ``added_mass_forward = -F_x^a xdd``, ``added_mass_normal = -F_xy^a ydd``,
    ``drag_forward = -F_x^d xd``, ``drag_normal = -F_xy^d yd``; plus the
    link kinematics and ``total_check`` = sum of all terms minus N m pdd_x.

    Args:
        model: a model whose fluid force on each link is eq. (1) (``model.link_fluid_force``).
        traj: a trajectory of ``model``.
        window: ``(t_start, t_end)`` [s].
    """
    if not model.link_fluid_force:
        raise ValueError(f"the propulsion decomposition (4) needs a model whose fluid force "
                         f"on each link is eq. (1) at the link's angle (the complex model); "
                         f"the {model.name} model's fluid forces are linearised")
    lk = link_kinematics(model, traj, window)
    P = dict(zip(model.param_names, traj.params))
    th = lk["theta"]
    m = force_maps(th.ravel(), P["c_t"], P["c_n"], P["mu_n"])
    F = {k: v.reshape(th.shape) for k, v in m.items()}
    terms = {"added_mass_forward": -F["F_a_x"] * lk["xdd"],
             "added_mass_normal": -F["F_a_xy"] * lk["ydd"],
             "drag_forward": -F["F_d_x"] * lk["xd"],
             "drag_normal": -F["F_d_xy"] * lk["yd"]}
    total = sum(v.sum(axis=1) for v in terms.values())
    terms["total_check"] = total - model.n_links * P["mass"] * lk["pdd_x"]
    terms.update(lk)
    return terms


def check_property_1(dec: dict) -> Check:
    """Where x_dot_i > 0 and x_ddot_i > 0 the forward-motion terms do not propel
    (<= 0) and the net propulsion comes from the normal-motion terms, which are
    positive on average and balance the forward-motion losses.

    Args:
        dec: the output of :func:`propulsion_decomposition`.
    """
    mask = (dec["xd"] > 0) & (dec["xdd"] > 0)
    fwd = dec["added_mass_forward"][mask], dec["drag_forward"][mask]
    fwd_max = float(max(np.max(f) for f in fwd))
    normal = float(np.mean((dec["added_mass_normal"] + dec["drag_normal"]).sum(axis=1)))
    forward = float(np.mean((dec["added_mass_forward"] + dec["drag_forward"]).sum(axis=1)))
    holds = fwd_max <= 1e-12 and normal > 0 and forward < 0
    return Check("property 1", holds,
                 {"samples": int(mask.sum()), "max_forward_term_when_xd_xdd_positive": fwd_max,
                  "mean_normal_propulsion": normal, "mean_forward_terms": forward,
                  "mean_total": normal + forward})


def check_property_2(dec: dict) -> Check:
    """On the trajectory: -F_xy^d y_dot > 0 where sgn(theta) = sgn(y_dot) (and < 0
    where they differ); -F_xy^a y_ddot > 0 where sgn(theta) = sgn(y_ddot).

    Args:
        dec: the output of :func:`propulsion_decomposition`.
    """
    th = dec["theta"]
    res, ok = {}, True
    for key, rate in (("drag_normal", "yd"), ("added_mass_normal", "ydd")):
        big = (np.abs(th) > 1e-6) & (np.abs(dec[rate]) > 1e-9)
        same = big & (np.sign(th) == np.sign(dec[rate]))
        diff = big & (np.sign(th) != np.sign(dec[rate]))
        ok_same = bool(np.all(dec[key][same] > 0))
        ok_diff = bool(np.all(dec[key][diff] < 0))
        res[f"{key}_positive_when_same_sign"] = ok_same
        res[f"{key}_negative_when_opposite_sign"] = ok_diff
        res[f"{key}_fraction_same_sign"] = float(same.sum() / max(big.sum(), 1))
        ok &= ok_same and ok_diff and same.sum() > 0
    return Check("property 2", ok, res)


def check_property_4(dec: dict) -> Check:
    """Where x_dot_i > 0 and x_ddot_i < 0, the forward added-mass term
    -F_x^a x_ddot_i propels (>= 0, > 0 for theta != 0).

    Args:
        dec: the output of :func:`propulsion_decomposition`.
    """
    mask = (dec["xd"] > 0) & (dec["xdd"] < 0)
    term = dec["added_mass_forward"][mask]
    th = dec["theta"][mask]
    nz = np.abs(th) > 1e-3
    holds = bool(mask.sum() > 0 and np.all(term >= -1e-15) and np.all(term[nz] > 0))
    return Check("property 4", holds,
                 {"samples": int(mask.sum()), "min_term": float(term.min()) if term.size else None,
                  "mean_term": float(term.mean()) if term.size else None})


# ---------------------------------------------------------------------------
# Proposition 1: turning

def turning_study(model: Model, *, pattern: str = "lateral", amplitude: float,
                  frequency: float, phase_shift: float, offset: float,
                  params=None, settle: float = 30.0, measure: float = 15.0,
                  controller: JointPD | None = None) -> dict:
    """Steady turning under a constant offset: simulate from rest, discard
    ``settle`` seconds, then take the heading change over ``measure`` seconds
    (rounded to whole periods) as the turning rate [rad/s] and average the
    forward velocity over the same periods.

    Args:
        model: the model.
        pattern: ``"lateral"`` or ``"eel"``.
        amplitude: alpha (joint unit).
        frequency: omega [rad/s].
        phase_shift: beta [rad].
        offset: the constant joint offset phi_0 (joint unit).
        params: coefficients (None: the model's preset).
        settle: time discarded first [s].
        measure: time measured over, rounded to whole periods [s].
        controller: the joint PD (default (41)).
    """
    g = Gait(pattern, amplitude, frequency, phase_shift, offset)
    T = g.period
    n_per = max(1, round(measure / T))
    t0 = math.ceil(settle / T) * T
    t1 = t0 + n_per * T
    ts = np.linspace(0.0, t1, int(round(t1 / T)) * 40 + 1)
    traj = simulate(model, g, controller, solver="idas", timepts=ts, params=params, rtol=1e-8,
                    atol=1e-8)
    m = traj.t >= t0 - 1e-9
    h = np.unwrap(traj.heading[m])
    # heading change over whole periods: exact for a periodic oscillation on a drift
    rate = float((h[-1] - h[0]) / (traj.t[m][-1] - traj.t[m][0]))
    return {"offset": offset, "frequency": frequency, "amplitude": amplitude,
            "turning_rate": rate,
            "forward_velocity": float(traj.forward_velocity[m][:-1].mean()),
            "average_joint_angle": float(traj.joint_coordinates[m][:-1].mean()),
            "trajectory": traj}


def check_proposition_1(by_offset: list[dict], by_speed: list[dict],
                        straight: dict) -> Check:
    """Turning direction from the sign of the average joint angle; |rate| grows with
    |phi_0| (``by_offset``, positive offsets in increasing order, and their
    mirror images) and with forward velocity (``by_speed``, same offset); no
    turning at zero offset (``straight``).

    Args:
        by_offset: turning studies at several offsets.
        by_speed: turning studies at one offset and several speeds.
        straight: a turning study at zero offset.
    """
    rates = [r["turning_rate"] for r in by_offset]
    signs_ok = all(np.sign(r["turning_rate"]) == np.sign(r["average_joint_angle"])
                   == np.sign(r["offset"]) for r in by_offset)
    pos = sorted((r for r in by_offset if r["offset"] > 0), key=lambda r: r["offset"])
    grow_offset = all(abs(b["turning_rate"]) > abs(a["turning_rate"])
                      for a, b in zip(pos, pos[1:]))
    sp = sorted(by_speed, key=lambda r: r["forward_velocity"])
    grow_speed = (all(b["forward_velocity"] > a["forward_velocity"] > 0 for a, b in zip(sp, sp[1:]))
                  and all(abs(b["turning_rate"]) > abs(a["turning_rate"])
                          for a, b in zip(sp, sp[1:])))
    smallest = min(abs(r) for r in rates)
    straight_ok = abs(straight["turning_rate"]) < 0.01 * smallest
    return Check("proposition 1", signs_ok and grow_offset and grow_speed and straight_ok,
                 {"signs_ok": signs_ok, "grows_with_offset": grow_offset,
                  "grows_with_forward_velocity": grow_speed, "straight_ok": straight_ok,
                  "by_offset": [(r["offset"], r["turning_rate"]) for r in by_offset],
                  "by_speed": [(r["forward_velocity"], r["turning_rate"]) for r in by_speed],
                  "straight_rate": straight["turning_rate"]})


# ---------------------------------------------------------------------------
# Proposition 2: link separation

def link_separation(traj: Trajectory, window, i: int = 3, j: int = 4) -> dict:
    """Position of the centre of link ``j`` relative to link ``i`` (1-based), along
    (``tangential``) and normal to (``normal``) the robot's forward direction over
    ``window``: the axis of its mean heading, oriented along the direction it
    actually moves (reversed if it swims backwards). The mean heading is used
    rather than the CM velocity direction because lateral undulation crabs by a
    few degrees, which would show up as a spurious normal offset.

    Args:
        traj: the trajectory.
        window: ``(t_start, t_end)`` [s].
        i, j: the two links (1-based).
    """
    m = traj.window_mask(window)
    h = traj.heading[m]
    chi = math.atan2(np.mean(np.sin(h)), np.mean(np.cos(h)))
    c, s = math.cos(chi), math.sin(chi)
    v = traj.cm_velocity[m].mean(axis=0)
    direction = 1.0 if c * v[0] + s * v[1] >= 0 else -1.0
    dx = traj.link_x[m, j - 1] - traj.link_x[m, i - 1]
    dy = traj.link_y[m, j - 1] - traj.link_y[m, i - 1]
    return {"t": traj.t[m], "tangential": direction * (c * dx + s * dy),
            "normal": direction * (-s * dx + c * dy), "frame_angle": chi,
            "moves_forward": direction > 0}


def check_proposition_2(sep: dict, link_spacing: float) -> Check:
    """Tangential separation nearly constant (standard deviation below a quarter of
    the normal one) and close to the link spacing, positive because the robot
    swims towards link N; normal separation oscillating about zero (mean below 5 %
    of its standard deviation).

    Args:
        sep: the output of :func:`link_separation`.
        link_spacing: the distance between neighbouring link centres [m].
    """
    tan, nor = sep["tangential"], sep["normal"]
    tan_mean, tan_std = float(tan.mean()), float(tan.std())
    nor_mean, nor_std = float(nor.mean()), float(nor.std())
    holds = (0.75 * link_spacing < tan_mean <= link_spacing * (1 + 1e-9)
             and tan_std < 0.25 * nor_std and abs(nor_mean) < 0.05 * nor_std)
    return Check("proposition 2", holds,
                 {"tangential_mean": tan_mean, "tangential_std": tan_std,
                  "tangential_range": float(np.ptp(tan)), "normal_mean": nor_mean,
                  "normal_std": nor_std, "normal_range": float(np.ptp(nor)),
                  "link_spacing": link_spacing})
