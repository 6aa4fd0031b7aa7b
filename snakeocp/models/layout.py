"""What a model declares about its state and its joints.

Both models are invariant under the planar motions: rotating the whole robot
by an angle ``a`` about the origin and translating it by ``d`` maps solutions
to solutions, because no force depends on where the robot is or which way it
points. How a state ``x = [q; v]`` transforms under such a motion is a fact of
the model's coordinates, written down once per model builder as a
:class:`PlanarLayout`:

* the CM position ``(p_x, p_y)`` rotates and translates;
* the heading is either a state of its own (the control-oriented model's
  ``theta``) or the mean of the absolute link angles (the complex model's
  ``theta_1 .. theta_N``, all of which turn with the body);
* the CM velocity is either given in the world frame (``p_x_dot, p_y_dot``:
  it rotates) or in the body frame (``v_t, v_n``: it does not).

The *reduced* state ``r`` leaves out the three cyclic coordinates (heading
``psi`` and position ``p``): the joint coordinates in place of the link angles
(complex) or the configuration without ``theta`` (control-oriented), then the
velocities with a world-frame CM velocity expressed in the heading frame.
``x = g(psi, p) . lift(r)`` and ``(r, psi, p) = reduce(x)`` are inverse to each
other.

:class:`JointLayout` says what a joint coordinate is (a revolute angle in rad or
a prismatic displacement in m), with the bounds that follow from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["JointLayout", "PlanarLayout", "REVOLUTE", "PRISMATIC"]

_CASADI = (ca.SX, ca.MX, ca.DM)


@dataclass(frozen=True)
class JointLayout:
    """What a joint coordinate ``phi_i`` is.

    Attributes:
        kind: ``"revolute"`` (a relative link angle) or ``"prismatic"`` (a relative
            normal displacement of the links).
        unit: unit of ``phi`` (``"rad"`` or ``"m"``).
        actuator_unit: unit of the joint actuator values (``"N m"`` or ``"N"``).
        limit: the largest meaningful ``|phi|``, in units of ``scale_param``
            (pi/2 rad for a revolute joint; one link length for a prismatic one).
        default_bound: the amplitude bound a problem uses when none is given, in
            the same units (60 deg; half a link length).
        scale_param: the model parameter that ``limit`` and ``default_bound``
            multiply (``"link_length"``), or None when they are absolute.
        per_radian: the amplitude in this joint's unit that the paper takes as
            equivalent to one radian of a revolute joint (1 for a revolute joint;
            0.043 m per 13.9 deg for the prismatic one, the amplitudes of Figs. 5
            and 6, which give the two models equal link angles).
        link_angle_limit: the largest link angle ``|theta_i|`` [rad], relative to
            the heading, for which the model's derivation holds, or None when it
            rests on no small-angle assumption. The prismatic joints of the
            control-oriented model come from Assumption 1 (``sin^2 theta_i = 0``,
            ``cos^2 theta_i = 1``, ``sin theta_i cos theta_i = theta_i``), valid for
            ``|theta_i| < 20 deg`` (Remark 3); its link angles are
            :meth:`link_angles`.
    """

    kind: str
    unit: str
    actuator_unit: str
    limit: float
    default_bound: float
    scale_param: str | None = None
    per_radian: float = 1.0
    link_angle_limit: float | None = None

    @property
    def is_angle(self) -> bool:
        """True when ``phi`` is an angle (and can be shown in degrees)."""
        return self.unit == "rad"

    def equivalent_amplitude(self, amplitude: float, other: JointLayout) -> float:
        """The amplitude for ``other``'s joints equivalent to ``amplitude`` of these
        (the paper's equivalence, see ``per_radian``).

        Args:
            amplitude: a joint amplitude (or offset) in this joint's unit.
            other: the joint layout of the model it is meant for.
        """
        if other.per_radian == self.per_radian:
            return amplitude
        return amplitude / self.per_radian * other.per_radian

    def link_angles(self, phi, link_length: float) -> np.ndarray:
        """The link angles relative to the heading [rad], shape (K, N), that joint
        coordinates ``phi`` (shape (K, N-1)) stand for: for prismatic joints the
        small-angle link angles ``theta_i = (phi_{i-1} + phi_i) / (2 l)`` of the
        control-oriented model's derivation (its eq. (22), ``phi_0 = phi_N = 0``),
        i.e. ``A^T phi / (2 l)``; for revolute joints the link angles about their
        mean, the complex model's heading.

        Args:
            phi: joint coordinates in this joint's unit, shape (K, N-1).
            link_length: the model's ``link_length`` [m] (prismatic joints only).
        """
        phi = np.atleast_2d(np.asarray(phi, dtype=float))
        k, m = phi.shape
        edge = np.zeros((k, 1))
        if self.kind == "prismatic":
            return (np.hstack([edge, phi]) + np.hstack([phi, edge])) / (2.0 * link_length)
        theta = np.hstack([edge, np.cumsum(phi, axis=1)])   # link i+1 = link i + phi_i
        return theta - theta.mean(axis=1, keepdims=True)


#: the complex model's joints: relative link angles [rad], torques [N m]
REVOLUTE = JointLayout("revolute", "rad", "N m", limit=math.pi / 2,
                       default_bound=math.radians(60.0))
#: the control-oriented model's joints: relative normal offsets [m], forces [N]
PRISMATIC = JointLayout("prismatic", "m", "N", limit=1.0, default_bound=0.5,
                        scale_param="link_length",
                        # Figs. 5/6: 0.043 m <-> 13.9 deg (scenarios.PAPER_AMPLITUDE)
                        per_radian=0.043 / math.radians(13.9),
                        link_angle_limit=math.radians(20.0))     # Remark 3


def _rot(angle, vx, vy):
    """``R(angle) (vx, vy)`` for CasADi expressions, numbers or arrays."""
    if isinstance(angle, _CASADI) or isinstance(vx, _CASADI):
        c, s = ca.cos(angle), ca.sin(angle)
    else:
        c, s = math.cos(angle), math.sin(angle)
    return c * vx - s * vy, s * vx + c * vy


@dataclass(frozen=True)
class PlanarLayout:
    """Where the planar symmetry acts in ``x = [q; v]`` (indices into x).

    Attributes:
        n_q: size of the configuration q.
        position: index of ``p_x`` (``p_y`` follows).
        velocity: index of the first CM velocity component (the second follows):
            ``(p_x_dot, p_y_dot)`` or ``(v_t, v_n)``.
        velocity_frame: ``"world"`` when those rotate with the body, ``"body"``
            when they are already body-frame components.
        heading: index of the heading state, or None when the heading is the mean
            of ``link_angles``.
        link_angles: ``(start, stop)`` of the absolute link angles in x, each of
            which turns with the body (None when the heading is a state).
    """

    n_q: int
    position: int
    velocity: int
    velocity_frame: str
    heading: int | None = None
    link_angles: tuple[int, int] | None = None

    def __post_init__(self):
        if (self.heading is None) == (self.link_angles is None):
            raise ValueError("a planar layout has either a heading state or link angles")
        if self.velocity_frame not in ("world", "body"):
            raise ValueError(f"velocity_frame must be 'world' or 'body', got "
                             f"{self.velocity_frame!r}")

    # ----------------------------------------------------------------- indices
    @property
    def n_reduced(self) -> int:
        """Size of the reduced state (the state less heading and position)."""
        return 2 * self.n_q - 3

    @property
    def reduced_velocity(self) -> int:
        """Index in the reduced state of the first CM velocity component (body frame)."""
        return self.velocity - 3

    def angle_indices(self) -> range:
        """The states that turn with the body (the heading or the link angles)."""
        if self.heading is not None:
            return range(self.heading, self.heading + 1)
        assert self.link_angles is not None     # one of the two is set (__post_init__)
        return range(*self.link_angles)

    def cyclic_indices(self) -> tuple[int, ...]:
        """Configuration states that the reduced state leaves out or replaces."""
        return tuple(self.angle_indices()) + (self.position, self.position + 1)

    def reduced_names(self, state_names, joint_names) -> list[str]:
        """Names of the reduced state's entries.

        Args:
            state_names: the model's state names (``x``).
            joint_names: names of the joint coordinates, standing for the
                link-angle block when the heading is the mean link angle.
        """
        q_names = self._q_pieces(state_names, joint_names)
        v_names = list(state_names[self.n_q:])
        if self.velocity_frame == "world":
            k = self.velocity - self.n_q
            v_names[k:k + 2] = ["v_body_x", "v_body_y"]
        return q_names + v_names

    def _q_pieces(self, q, joints):
        """The reduced configuration as a list built from ``q`` (a sequence of
        entries or names) with ``joints`` standing for the link-angle block."""
        out = []
        skip = set(self.cyclic_indices())
        start = self.link_angles[0] if self.link_angles is not None else None
        for i in range(self.n_q):
            if i == start:
                out.extend(joints)
            elif i not in skip:
                out.append(q[i])
        return out

    # ------------------------------------------------------- planar operations
    def heading_of(self, x):
        """The heading of a state: the heading state or the mean link angle.

        Args:
            x: a state, CasADi column (SX, MX or DM).
        """
        if self.heading is not None:
            return x[self.heading]
        a, b = self.link_angles
        return ca.sum1(x[a:b]) / (b - a)

    def rotate(self, x, angle):
        """A state turned about the origin; the result has the type of ``x``.

        Args:
            x: a CasADi column, or a numeric array with the states along its last
                axis (e.g. samples (K, n_x)).
            angle: the rotation [rad] (a number or a CasADi scalar).
        """
        i, j = self.position, self.velocity
        y = _entries(x)
        for k in self.angle_indices():
            y[k] = y[k] + angle
        y[i], y[i + 1] = _rot(angle, y[i], y[i + 1])
        if self.velocity_frame == "world":
            y[j], y[j + 1] = _rot(angle, y[j], y[j + 1])
        return _assemble(x, y)

    def translate(self, x, offset):
        """A state moved in the plane; the result has the type of ``x``.

        Args:
            x: a CasADi column, or a numeric array with the states along its last axis.
            offset: ``(dx, dy)`` [m].
        """
        i = self.position
        y = _entries(x)
        y[i], y[i + 1] = y[i] + offset[0], y[i + 1] + offset[1]
        return _assemble(x, y)

    def reduce(self, x):
        """``x -> (r, psi, p)``: reduced state, heading [rad], CM position [m].

        Args:
            x: a state, CasADi column (numbers are turned into a DM).
        """
        if not isinstance(x, _CASADI):
            x = ca.DM(np.asarray(x, dtype=float).ravel())
        n_q, i = self.n_q, self.position
        psi = self.heading_of(x)
        joints = []
        if self.link_angles is not None:
            a, b = self.link_angles
            joints = [x[a + 1:b] - x[a:b - 1]]            # phi_i = theta_{i+1} - theta_i
        q_part = self._q_pieces(_runs(x, self.n_q, self.cyclic_indices()), joints)
        v_part = [x[n_q:]]
        if self.velocity_frame == "world":
            j = self.velocity
            vb = ca.vertcat(*_rot(-psi, x[j], x[j + 1]))
            v_part = [x[n_q:j], vb, x[j + 2:]]
        r = ca.vertcat(*[piece for piece in q_part if piece is not None], *v_part)
        return r, psi, x[i:i + 2]

    def lift(self, r, psi=0.0, pos=(0.0, 0.0)):
        """``(r, psi, p) -> x = g(psi, p) . lift(r)``, the inverse of :meth:`reduce`.

        Args:
            r: the reduced state (CasADi column or numbers).
            psi: the heading [rad].
            pos: the CM position ``(p_x, p_y)`` [m].
        """
        if not isinstance(r, _CASADI):
            r = ca.DM(np.asarray(r, dtype=float).ravel())
        pos = ca.vertcat(pos[0], pos[1])
        pieces, k = [], 0
        skip = set(self.cyclic_indices())
        for i in range(self.n_q):
            if self.link_angles is not None and i == self.link_angles[0]:
                a, b = self.link_angles
                phi = r[k:k + b - a - 1]
                k += b - a - 1
                cum = ca.vertcat(0, ca.cumsum(phi))
                pieces.append(cum - ca.sum1(cum) / (b - a) + psi)
            elif i == self.heading:
                pieces.append(psi)
            elif i == self.position:
                pieces.append(pos)
            elif i not in skip:
                pieces.append(r[k])
                k += 1
        if self.velocity_frame == "world":
            j = k + self.velocity - self.n_q
            pieces += [r[k:j], ca.vertcat(*_rot(psi, r[j], r[j + 1])), r[j + 2:]]
        else:
            pieces.append(r[k:])
        return ca.vertcat(*pieces)


def _runs(x, n_q, skip):
    """``x``'s configuration entries as a list indexed like q, with the entries in
    ``skip`` replaced by None."""
    return [None if i in skip else x[i] for i in range(n_q)]


def _entries(x) -> list:
    """The states of ``x`` as a list: entries of a CasADi column, or the slices
    along the last axis of a numeric array."""
    if isinstance(x, _CASADI):
        return [x[k] for k in range(x.shape[0])]
    x = np.asarray(x, dtype=float)
    return [x[..., k] for k in range(x.shape[-1])]


def _assemble(like, entries):
    """Inverse of :func:`_entries`: a column or an array like ``like``."""
    if isinstance(like, _CASADI):
        return ca.vertcat(*entries)
    return np.stack(entries, axis=-1)
