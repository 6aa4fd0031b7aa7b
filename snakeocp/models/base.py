"""The model object shared by both snake-robot models.

Both models are mechanical systems written in the same form::

    x = [q; v]                       state (q: configuration, v: velocities)
    qdot = kinematics(q, v)          identity for the complex model, (40a-d) otherwise
    M(q, p) vdot = b(q, v, p) + B(q, p) u      dynamics, linear in vdot and u
    phi = S q,  phidot = S v,  phiddot = S vdot   joint coordinates

The dynamics is written once per model as an implicit *residual*
``r(x, vdot, u, p) = M vdot - b - B u``; every other Function (explicit ODE, mass
matrix, the partially feedback-linearised closed loop, outputs) is derived from
that one graph, so simulation, linearisation, collocation and calibration all see
the same equations.

Function signatures follow python-control's argument order ``(t, x, u, p)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import casadi as ca
import numpy as np

from .torque import computed_torque
from .layout import JointLayout, PlanarLayout

__all__ = ["Model", "build_model", "OUTPUT_NAMES"]

OUTPUT_NAMES = ("cm_position", "cm_velocity", "heading", "forward_velocity",
                "link_x", "link_y", "link_angles", "joint_coordinates",
                "joint_velocities", "power")


#: the key in :meth:`Model.cached` of the name of the stored graph the model was read
#: from or stored as (set by :func:`snakeocp.models.make_model`)
STORED_GRAPH = ("stored_graph",)


@dataclass(frozen=True, eq=False, repr=False)   # its own __repr__ (compact)
class Model:
    """A snake-robot model as a set of CasADi Functions with named inputs.

    Attributes:
        name: ``"complex"`` or ``"control-oriented"``.
        n_links: number of links N.
        state_names, input_names, param_names: names of the entries of x, u, p.
        n_q: size of the configuration q (x = [q; v], len(v) == n_q).
        joint_selector: the (N-1) x n_q matrix S with phi = S q.
        options: structural options the graph was built with.
        residual: ``residual(x, vdot, u, p) -> r``, the implicit dynamics (IDAS).
        ode: ``ode(t, x, u, p) -> xdot``, explicit form (CVODES, linearisation).
        kinematics: ``kinematics(x, p) -> qdot``.
        mass_matrix: ``mass_matrix(x, p) -> M``.
        bias: ``bias(x, p) -> b`` (forces with u = 0).
        input_matrix: ``input_matrix(x, p) -> B``.
        computed_torque: ``computed_torque(x, ubar, p) -> (vdot, u)``: the actuator
            torques (forces) ``u`` that realise the commanded joint accelerations
            ``ubar`` (partial feedback linearisation, reading note 7).
        outputs: ``outputs(x, u, p) -> (cm_position, cm_velocity, heading,
            forward_velocity, link_x, link_y, link_angles, joint_coordinates,
            joint_velocities, power)``.
        energy: ``energy(x, p) -> E`` kinetic energy of bodies and added mass.
        default_params: the numeric parameter vector of the preset the model was
            built from.
        joint: what a joint coordinate is (:class:`~snakeocp.models.layout.JointLayout`:
            kind, unit, actuator unit, bounds).
        planar: how the state transforms under planar rotation and translation
            (:class:`~snakeocp.models.layout.PlanarLayout`); :meth:`rotate`,
            :meth:`translate`, :meth:`reduce`, :meth:`lift` and :meth:`anchor`
            act through it.
        link_fluid_force: True when the fluid force on each link is eq. (1) at the
            link's own angle and velocity (what the propulsion decomposition (4)
            decomposes); False for a model whose fluid forces are linearised.
    """

    name: str
    n_links: int
    n_q: int
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    param_names: tuple[str, ...]
    joint_selector: np.ndarray
    options: dict
    residual: ca.Function
    ode: ca.Function
    kinematics: ca.Function
    mass_matrix: ca.Function
    bias: ca.Function
    input_matrix: ca.Function
    computed_torque: ca.Function
    outputs: ca.Function
    energy: ca.Function
    default_params: np.ndarray
    joint: JointLayout
    planar: PlanarLayout
    link_fluid_force: bool = False
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __repr__(self) -> str:
        opts = f", options={self.options}" if self.options else ""
        return (f"Model({self.name!r}, n_links={self.n_links}, n_x={self.n_x}, "
                f"n_u={self.n_u}, n_p={self.n_p}, joints={self.joint.kind} "
                f"[{self.joint.unit}]{opts})")

    # ----------------------------------------------------------------- sizes

    @property
    def n_x(self) -> int:
        return 2 * self.n_q

    @property
    def n_u(self) -> int:
        return self.n_links - 1

    @property
    def n_p(self) -> int:
        return len(self.param_names)

    @property
    def joint_unit(self) -> str:
        """Unit of the joint coordinates, ``self.joint.unit`` (``"rad"`` or ``"m"``)."""
        return self.joint.unit

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``phi1 .. phi{N-1}``."""
        return tuple(f"phi{i + 1}" for i in range(self.n_u))

    def cached(self, key, build: Callable[[], Any]):
        """The object stored under ``key`` in this model's cache, built by
        ``build()`` the first time it is asked for.

        Everything derived from the model's graph (closed-loop Functions,
        integrators, Jacobians) is cached here, so that one model serves every
        run.

        Args:
            key: a hashable tuple whose first entry names the kind of object.
            build: makes the object (called once per key).
        """
        try:
            return self._cache[key]
        except KeyError:
            value = self._cache[key] = build()
            return value

    def graph_identity(self, what: str) -> str | None:
        """What identifies the Function ``what`` derived from this model's graph by
        this version of the package: the name under which its compiled library's
        key is remembered (``known_as`` of :func:`snakeocp.compiled.compile_function`;
        serialising the complex model's actuator function for it takes 5 ms). It is
        the name of the stored graph the model was read from or stored as (its
        digest covers the model's name, links and options, the package's source and
        CasADi's version) and ``what``; None for a model not made by
        :func:`snakeocp.models.make_model` with compilation on.

        Args:
            what: how the Function is derived, unique among the model's Functions
                (``"closed_loop acceleration u"``).
        """
        graph = self.cached(STORED_GRAPH, lambda: None)
        return None if graph is None else f"{graph}\n{what}"

    # ----------------------------------------------------------------- values
    def params_vector(self, params: Any = None) -> np.ndarray:
        """Numeric parameter vector.

        Args:
            params: None (the preset), a params dataclass or an array in
                ``param_names`` order.
        """
        if params is None:
            return np.array(self.default_params, dtype=float)
        if hasattr(params, "vector"):
            if getattr(params, "n_links", self.n_links) != self.n_links:
                raise ValueError(
                    f"params.n_links = {params.n_links} but the model was built for "
                    f"n_links = {self.n_links}")
            return np.asarray(params.vector(), dtype=float)
        try:
            p = np.asarray(params, dtype=float).ravel()
        except (TypeError, ValueError):
            raise TypeError(f"params must be None, a params dataclass or {self.n_p} numbers "
                            f"{self.param_names}, got {params!r}") from None
        if p.size != self.n_p:
            raise ValueError(f"params must have {self.n_p} entries {self.param_names}, "
                             f"got {p.size}")
        return p

    def param(self, name: str, params: Any = None) -> float:
        """One coefficient by name, e.g. ``model.param("link_length")``.

        Args:
            name: an entry of ``param_names``.
            params: as for :meth:`params_vector`.
        """
        if name not in self.param_names:
            raise ValueError(f"the {self.name} model has no parameter {name!r}; it has "
                             f"{self.param_names}")
        return float(self.params_vector(params)[self.param_names.index(name)])

    def joint_limit(self, params: Any = None) -> float:
        """The largest meaningful ``|phi_i|`` (pi/2 rad, or a link length) in
        ``self.joint_unit``.

        Args:
            params: as for :meth:`params_vector` (a prismatic joint's limit scales
                with the link length).
        """
        return self._joint_scaled(self.joint.limit, params)

    def default_joint_bound(self, params: Any = None) -> float:
        """The joint amplitude bound used when a problem gives none (60 deg, or half
        a link length), in ``self.joint_unit``.

        Args:
            params: as for :meth:`params_vector`.
        """
        return self._joint_scaled(self.joint.default_bound, params)

    def _joint_scaled(self, value: float, params) -> float:
        if self.joint.scale_param is None:
            return value
        return value * self.param(self.joint.scale_param, params)

    # ---------------------------------------------------------------- outputs
    def output_dict(self, x, u=None, p=None) -> dict:
        """Every output of :attr:`outputs` by name at one point (CasADi values).

        Args:
            x: the state (numbers or a CasADi column).
            u: the actuator values (default zero; only ``power`` depends on them).
            p: the coefficients (default: the model's preset).
        """
        u = ca.DM.zeros(self.n_u) if u is None else u
        p = self.default_params if p is None else p
        return self.outputs(x=x, u=u, p=p)

    def output(self, name: str, x, u=None, p=None):
        """One named output, e.g. ``model.output("heading", x)``.

        Args:
            name: one of :data:`OUTPUT_NAMES`.
            x, u, p: as for :meth:`output_dict`.
        """
        if name not in OUTPUT_NAMES:
            raise ValueError(f"unknown output {name!r}; choose from {OUTPUT_NAMES}")
        return self.output_dict(x, u, p)[name]

    def to_nlsys(self, **options):
        """The model as a :class:`control.NonlinearIOSystem` with named states,
        inputs and outputs (see :func:`snakeocp.control_systems.to_nlsys`).

        Args:
            **options: ``outputs``, ``params``, ``name`` of
                :func:`~snakeocp.control_systems.to_nlsys`.
        """
        from ..control_systems import to_nlsys

        return to_nlsys(self, **options)

    # ------------------------------------------------------ planar symmetry
    @property
    def reduced_names(self) -> list[str]:
        """Names of the entries of the reduced state (see :meth:`reduce`)."""
        return self.planar.reduced_names(self.state_names, self.joint_names)

    @property
    def n_reduced(self) -> int:
        return self.planar.n_reduced

    def rotate(self, x, angle):
        """The state of the robot turned about the origin.

        Args:
            x: a CasADi column, or numbers with the states along the last axis.
            angle: the rotation [rad].
        """
        return self.planar.rotate(x, angle)

    def translate(self, x, offset):
        """The state of the robot moved in the plane.

        Args:
            x: a CasADi column, or numbers with the states along the last axis.
            offset: ``(dx, dy)`` [m].
        """
        return self.planar.translate(x, offset)

    def reduce(self, x):
        """``x -> (r, psi, p)``: the reduced state (shape and body-frame velocities),
        the heading and the CM position. CasADi in and out (numbers give DM).

        Args:
            x: the state.
        """
        return self.planar.reduce(x)

    def lift(self, r, psi=0.0, pos=(0.0, 0.0)):
        """``(r, psi, p) -> x``, the inverse of :meth:`reduce`.

        Args:
            r: the reduced state.
            psi: the heading [rad].
            pos: the CM position ``(p_x, p_y)`` [m].
        """
        return self.planar.lift(r, psi, pos)

    def anchor(self, X) -> np.ndarray:
        """Sampled states ``X`` (K, n_x) moved and turned so that the CM position and
        the heading are zero at the first sample.

        Args:
            X: sampled states, one row per sample.
        """
        X = np.array(X, dtype=float)
        i = self.planar.position
        h0 = float(self.cached(("state_heading",), self._state_heading_function)(X[0]))
        return self.rotate(self.translate(X, (-X[0, i], -X[0, i + 1])), -h0)

    def _state_heading_function(self) -> ca.Function:
        x = ca.SX.sym("x", self.n_x)
        return ca.Function("state_heading", [x], [self.planar.heading_of(x)], ["x"],
                           ["heading"])

    # ------------------------------------------------------------- sampling
    def evaluate_outputs(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> dict:
        """Outputs along a trajectory, a dict of (K, ...) arrays by output name.

        Args:
            x: states (K, n_x).
            u: actuator values (K, N-1).
            p: the coefficient vector.
        """
        x = np.atleast_2d(x)
        u = np.atleast_2d(u)
        k = x.shape[0]
        batched = self.cached(("outputs_batch",), self._outputs_batch)
        res = batched(x.T, u.T, np.asarray(p, dtype=float).ravel(), k=k)
        return {name: val[0] if val.shape[0] == 1 else val.T
                for name, val in zip(OUTPUT_NAMES, res)}

    def _outputs_batch(self):
        """:attr:`outputs` batched; for a model made from a stored graph, its compiled
        library is found by the graph's identity, and :attr:`outputs` deserialised
        only when it is not."""
        from ..batch import batch_function

        known = self.graph_identity("outputs")
        if known is None:
            return batch_function(self.outputs)
        return batch_function(lambda: self.outputs, known_as=known, name="outputs")


def build_model(*, name: str, n_links: int, q: ca.SX, v: ca.SX, p: ca.SX,
                vdot: ca.SX, u: ca.SX, qdot: ca.SX, residual: ca.SX,
                joint_selector: np.ndarray, state_names, param_names,
                cm_position: ca.SX, cm_velocity: ca.SX, heading: ca.SX,
                forward_velocity: ca.SX, link_x: ca.SX, link_y: ca.SX,
                link_angles: ca.SX, energy: ca.SX, default_params: np.ndarray,
                options: dict, joint: JointLayout, planar: PlanarLayout,
                link_fluid_force: bool) -> Model:
    """Derive every Function of a :class:`Model` from its implicit residual.

    Args:
        name: the model's name.
        n_links: number of links N.
        q, v, p, vdot, u: the symbols of configuration, velocities, coefficients,
            accelerations and actuator values.
        qdot: the kinematics, ``qdot`` as an expression in ``q``, ``v``, ``p``.
        residual: ``M vdot - b - B u``, linear in ``vdot`` and ``u``.
        joint_selector: ``S`` with ``phi = S q``.
        state_names, param_names: names of the entries of x and p.
        cm_position, cm_velocity, heading, forward_velocity, link_x, link_y, link_angles:
            the outputs, expressions in the state (and ``p``).
        energy: the kinetic energy.
        default_params: the preset's coefficient vector.
        options: the structural options the graph was built with.
        joint: what a joint coordinate is.
        planar: how the state transforms under planar motions.
        link_fluid_force: whether the fluid force on each link is eq. (1).
    """
    x = ca.vertcat(q, v)
    t = ca.SX.sym("t")
    n_q = q.shape[0]
    n_u = u.shape[0]
    S = np.asarray(joint_selector, dtype=float)

    mass = ca.jacobian(residual, vdot)
    input_matrix = -ca.jacobian(residual, u)
    bias = -ca.substitute(residual, ca.vertcat(vdot, u), ca.DM.zeros(n_q + n_u))

    vdot_explicit = ca.solve(mass, bias + ca.mtimes(input_matrix, u))
    xdot = ca.vertcat(qdot, vdot_explicit)

    ubar = ca.SX.sym("ubar", n_u)
    ct_vdot, ct_u = computed_torque(residual, vdot, u, ubar, S, mass, bias, input_matrix,
                                    ca.vertcat(q, v, p))

    joint_coordinates = ca.mtimes(ca.DM(S), q)
    joint_velocities = ca.mtimes(ca.DM(S), v)
    power = ca.dot(u, joint_velocities)

    input_names = tuple(f"u{i + 1}" for i in range(n_u))
    return Model(
        name=name,
        n_links=n_links,
        n_q=n_q,
        state_names=tuple(state_names),
        input_names=input_names,
        param_names=tuple(param_names),
        joint_selector=S,
        options=dict(options),
        residual=ca.Function("residual", [x, vdot, u, p], [residual],
                             ["x", "vdot", "u", "p"], ["r"]),
        ode=ca.Function("ode", [t, x, u, p], [xdot], ["t", "x", "u", "p"], ["xdot"]),
        kinematics=ca.Function("kinematics", [x, p], [qdot], ["x", "p"], ["qdot"]),
        mass_matrix=ca.Function("mass_matrix", [x, p], [mass], ["x", "p"], ["M"]),
        bias=ca.Function("bias", [x, p], [bias], ["x", "p"], ["b"]),
        input_matrix=ca.Function("input_matrix", [x, p], [input_matrix],
                                 ["x", "p"], ["B"]),
        computed_torque=ca.Function("computed_torque", [x, ubar, p], [ct_vdot, ct_u],
                                    ["x", "ubar", "p"], ["vdot", "u"]),
        outputs=ca.Function("outputs", [x, u, p],
                            [cm_position, cm_velocity, heading, forward_velocity,
                             link_x, link_y, link_angles, joint_coordinates,
                             joint_velocities, power],
                            ["x", "u", "p"], list(OUTPUT_NAMES)),
        energy=ca.Function("energy", [x, p], [energy], ["x", "p"], ["E"]),
        default_params=np.asarray(default_params, dtype=float),
        joint=joint,
        planar=planar,
        link_fluid_force=link_fluid_force,
    )
