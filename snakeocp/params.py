"""Robot and fluid parameters of both models, as frozen, validated dataclasses.

Units are SI throughout. The complex model (Section II of the paper and its
reference [1]) uses the *half* link length ``l``; the control-oriented model
(Section IV) uses the *full* link length ``l`` (the distance between adjacent
link centres). Each class documents which one it holds.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

__all__ = [
    "ComplexParams",
    "ControlOrientedParams",
    "EllipticLink",
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_integer",
    "MODEL_NAMES",
    "canonical_model_name",
    "params_class",
    "paper_params",
    "PARAMS_CLASSES",
]

#: the two models, by their canonical names
MODEL_NAMES = ("complex", "control-oriented")


def canonical_model_name(name) -> str | None:
    """``"complex"`` or ``"control-oriented"`` for a model name as users write it
    (any case, ``_`` for ``-``, the aliases ``control`` and ``co``); None if unknown.

    Args:
        name: the name as given (any object; it is converted with ``str``).
    """
    key = str(name).replace("_", "-").lower()
    if key in ("control", "co"):
        key = "control-oriented"
    return key if key in MODEL_NAMES else None


def check_finite(name: str, value: float) -> float:
    """``value`` as a float, or a ValueError naming ``name`` if it is not finite.

    Args:
        name: the parameter's name, as the message shows it.
        value: the number to check.
    """
    if isinstance(value, (bool, str, bytes)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} "
                        f"{value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


def check_positive(name: str, value: float, unit: str = "") -> float:
    """``value`` as a float, or a ValueError naming ``name`` unless it is finite and > 0.

    Args:
        name: the parameter's name, as the message shows it.
        value: the number to check.
        unit: its unit, shown in the message (e.g. ``"kg"``).
    """
    value = check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0{(' ' + unit) if unit else ''}, got {value!r}")
    return value


def check_nonnegative(name: str, value: float, unit: str = "") -> float:
    """``value`` as a float, or a ValueError naming ``name`` unless it is finite and >= 0.

    Args:
        name: the parameter's name, as the message shows it.
        value: the number to check.
        unit: its unit, shown in the message (e.g. ``"kg"``).
    """
    value = check_finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name} must be >= 0{(' ' + unit) if unit else ''}, got {value!r}")
    return value


def _warn_no_propulsion(c_t: float, c_n: float) -> None:
    if c_n <= c_t:
        warnings.warn(f"c_n = {c_n} <= c_t = {c_t}: anisotropic drag is what propels the "
                      "robot (Property 1); with c_n <= c_t no forward propulsion is possible",
                      UserWarning, stacklevel=3)


def check_integer(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, or a TypeError/ValueError naming ``name`` unless it is a
    whole number (not a bool) in ``[low, high]``.

    Args:
        name: the parameter's name, as the message shows it.
        value: the number to check (an int, or a float with a whole value).
        low, high: the allowed range (None: unbounded on that side).
    """
    if isinstance(value, (bool, str, bytes)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    if not (math.isfinite(value) and int(value) == value):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        bracket = f"[{'-inf' if low is None else low}, {'inf' if high is None else high}]"
        raise ValueError(f"{name} must be in {bracket}, got {value}")
    return value


def _check_current(current) -> tuple[float, float]:
    if isinstance(current, (str, bytes)) or not hasattr(current, "__len__") \
            or len(current) != 2:
        raise ValueError(f"current must be (V_x, V_y) in m/s, got {current!r}")
    return (check_finite("current[0]", current[0]), check_finite("current[1]", current[1]))


def _check_links(n_links: int) -> int:
    if isinstance(n_links, bool) or not isinstance(n_links, (int, float, np.number)) \
            or not math.isfinite(n_links) or int(n_links) != n_links:
        raise ValueError(f"n_links must be an integer >= 2, got {n_links!r}")
    n_links = int(n_links)
    if not 2 <= n_links <= 100:
        raise ValueError(f"n_links must be in [2, 100], got {n_links}")
    return n_links


@dataclass(frozen=True)
class EllipticLink:
    """Geometry of one elliptic link and the fluid it moves in.

    Attributes:
        semi_axis_a: semi-axis of the cross section normal to the swimming plane's
            normal direction, a [m] (the side the fluid sees when moving sideways).
        semi_axis_b: the other semi-axis of the cross section, b [m].
        half_length: half the link length, l [m] (link length 2l).
        density: fluid density rho [kg/m^3].
        friction_coefficient: skin friction coefficient C_f [-].
        drag_coefficient: normal drag coefficient C_D [-].
        added_mass_coefficient: added mass coefficient C_A [-].
        added_inertia_coefficient: added inertia coefficient C_M [-].
    """

    semi_axis_a: float = 0.03
    semi_axis_b: float = 0.05
    half_length: float = 0.07
    density: float = 1000.0
    friction_coefficient: float = 0.03
    drag_coefficient: float = 1.0
    added_mass_coefficient: float = 1.0
    added_inertia_coefficient: float = 1.0

    def __post_init__(self):
        for f in fields(self):
            check_positive(f.name, getattr(self, f.name))


@dataclass(frozen=True)
class ComplexParams:
    """Parameters of the complex (revolute-joint) model, Section II and [1].

    Attributes:
        n_links: number of links N [-], in [2, 100].
        mass: mass of one link m [kg].
        half_length: half link length l [m]; adjacent centres are 2l apart.
        inertia: moment of inertia of one link about its centre J [kg m^2].
        c_t: linear drag coefficient, tangential [N s/m].
        c_n: linear drag coefficient, normal [N s/m].
        mu_n: added mass in the normal direction [kg].
        lambda_1: added-mass fluid torque coefficient [kg m^2].
        lambda_2: linear drag torque coefficient [N m s].
        lambda_3: nonlinear drag torque coefficient [N m s^2].
        c_t2: quadratic drag coefficient, tangential [N s^2/m^2] (used only when
            the model is built with ``quadratic_drag=True``).
        c_n2: quadratic drag coefficient, normal [N s^2/m^2] (idem).
        current: constant irrotational current (V_x, V_y) [m/s] (used only when
            the model is built with ``current=True``).
    """

    n_links: int = 10
    mass: float = 0.6597
    half_length: float = 0.07
    inertia: float = 0.6597 * 0.07**2 / 3.0
    c_t: float = 0.2639
    c_n: float = 4.2
    mu_n: float = 0.3957
    lambda_1: float = 2.2988e-7
    lambda_2: float = 4.3103e-4
    lambda_3: float = 0.0
    c_t2: float = 0.2639
    c_n2: float = 4.2
    current: tuple[float, float] = (0.0, 0.0)

    #: order of the symbolic parameter vector of the complex model
    SYMBOLS = ("mass", "half_length", "inertia", "c_t", "c_n", "mu_n",
               "lambda_1", "lambda_2", "lambda_3", "c_t2", "c_n2",
               "current_x", "current_y")

    def __post_init__(self):
        object.__setattr__(self, "n_links", _check_links(self.n_links))
        check_positive("mass", self.mass, "kg")
        check_positive("half_length", self.half_length, "m")
        check_positive("inertia", self.inertia, "kg m^2")
        for name in ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3",
                     "c_t2", "c_n2"):
            check_nonnegative(name, getattr(self, name))
        _warn_no_propulsion(self.c_t, self.c_n)
        object.__setattr__(self, "current", _check_current(self.current))

    @classmethod
    def paper(cls, n_links: int = 10) -> "ComplexParams":
        """The complex-model preset of Section V-A (no nonlinear torque, lambda_3 = 0).

        Args:
            n_links: number of links N.
        """
        return cls(n_links=n_links)

    @classmethod
    def from_geometry(cls, link: EllipticLink | None = None, n_links: int = 10,
                      **overrides) -> "ComplexParams":
        """Coefficients from elliptic link geometry (reading notes, 'Parameters').

        ``lambda_3`` is the geometric value here; :meth:`paper` sets it to zero as
        the paper's comparison does.

        Args:
            link: the link geometry and fluid (default :class:`EllipticLink`).
            n_links: number of links N.
            **overrides: fields set directly, in place of their geometric values.
        """
        g = link or EllipticLink()
        a, b, l, rho = g.semi_axis_a, g.semi_axis_b, g.half_length, g.density
        cf, cd, ca, cm = (g.friction_coefficient, g.drag_coefficient,
                          g.added_mass_coefficient, g.added_inertia_coefficient)
        mass = rho * math.pi * a * b * 2 * l             # neutrally buoyant
        c_t = 0.5 * rho * math.pi * cf * (a + b) / 2 * 2 * l
        c_n = 0.5 * rho * cd * 2 * a * 2 * l
        values: dict = dict(
            n_links=n_links,
            mass=mass,
            half_length=l,
            inertia=mass * l**2 / 3.0,                   # slender rod of length 2l
            c_t=c_t,
            c_n=c_n,
            mu_n=rho * math.pi * ca * a**2 * 2 * l,
            lambda_1=rho * math.pi * cm * (a**2 - b**2) ** 2 * l**3 / 12,
            lambda_2=rho * math.pi * cf * (a + b) * l**3 / 6,
            lambda_3=rho * math.pi * cf * (a + b) * l**4 / 8,
            c_t2=c_t,
            c_n2=c_n,
        )
        values.update(overrides)
        return cls(**values)

    def vector(self) -> np.ndarray:
        """Numeric parameter vector in the order of :attr:`SYMBOLS`."""
        return np.array([self.mass, self.half_length, self.inertia, self.c_t,
                         self.c_n, self.mu_n, self.lambda_1, self.lambda_2,
                         self.lambda_3, self.c_t2, self.c_n2, *self.current])

    def replace(self, **changes) -> "ComplexParams":
        """A copy with some fields changed (validated again).

        Args:
            **changes: field names and their new values.
        """
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["current"] = list(self.current)
        return d


@dataclass(frozen=True)
class ControlOrientedParams:
    """Parameters of the control-oriented (prismatic-joint) model, eq. (40).

    Attributes:
        n_links: number of links N [-], in [2, 100].
        mass: mass of one link m [kg].
        link_length: full link length l [m] (distance between adjacent centres).
        c_t: tangential drag coefficient [N s/m].
        c_n: normal drag coefficient [N s/m].
        mu_n: added mass in the normal direction [kg].
        lambda_1: rotational damping, eq. (37) [1/s].
        lambda_2: turning gain, eq. (35) [1/m^2].
        lambda_3: added-mass rotational coefficient, eq. (36) [-].
        current: constant irrotational current (V_x, V_y) in the global frame
            [m/s] (used only when the model is built with ``current=True``;
            docs/control-oriented-model.md, section 10).
    """

    n_links: int = 10
    mass: float = 0.6597
    link_length: float = 0.14
    c_t: float = 0.45
    c_n: float = 5.0
    mu_n: float = 0.4
    lambda_1: float = 0.5
    lambda_2: float = 20.0
    lambda_3: float = 0.01
    current: tuple[float, float] = (0.0, 0.0)

    SYMBOLS = ("mass", "link_length", "c_t", "c_n", "mu_n",
               "lambda_1", "lambda_2", "lambda_3", "current_x", "current_y")
    #: the fluid coefficients a calibration may fit
    COEFFICIENTS = ("c_t", "c_n", "mu_n", "lambda_1", "lambda_2", "lambda_3")

    def __post_init__(self):
        object.__setattr__(self, "n_links", _check_links(self.n_links))
        check_positive("mass", self.mass, "kg")
        check_positive("link_length", self.link_length, "m")
        for name in self.COEFFICIENTS:
            check_nonnegative(name, getattr(self, name))
        _warn_no_propulsion(self.c_t, self.c_n)
        object.__setattr__(self, "current", _check_current(self.current))

    @property
    def current_x(self) -> float:
        """V_x [m/s], the entry ``current_x`` of the parameter vector."""
        return self.current[0]

    @property
    def current_y(self) -> float:
        """V_y [m/s], the entry ``current_y`` of the parameter vector."""
        return self.current[1]

    @classmethod
    def paper(cls, n_links: int = 10) -> "ControlOrientedParams":
        """The control-oriented preset of Section V-A (tuned by hand in the paper).

        Args:
            n_links: number of links N.
        """
        return cls(n_links=n_links)

    def vector(self) -> np.ndarray:
        return np.array([getattr(self, s) for s in self.SYMBOLS], dtype=float)

    def replace(self, **changes) -> "ControlOrientedParams":
        """A copy with some fields changed (validated again).

        Args:
            **changes: field names and their new values.
        """
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["current"] = list(self.current)
        return d

    def coefficients(self) -> dict:
        return {k: getattr(self, k) for k in self.COEFFICIENTS}


#: the coefficient class of each model, by canonical name
PARAMS_CLASSES = {"complex": ComplexParams, "control-oriented": ControlOrientedParams}


def params_class(model: str):
    """The coefficient class of ``model``.

    Args:
        model: a model name (see :func:`canonical_model_name`).
    """
    key = canonical_model_name(model)
    if key is None:
        raise ValueError(f"model must be 'complex' or 'control-oriented', got {model!r}")
    return PARAMS_CLASSES[key]


def paper_params(model: str, n_links: int = 10):
    """The paper's coefficients of ``model`` for ``n_links`` links.

    Args:
        model: a model name (see :func:`canonical_model_name`).
        n_links: number of links N.
    """
    return params_class(model).paper(n_links)
