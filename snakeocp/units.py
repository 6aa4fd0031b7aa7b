"""Units of states, coefficients and outputs, and the provenance written into files.

Units are SI strings that UDUNITS (and so CF readers) parse: ``m``, ``m/s``,
``rad``, ``rad/s``, ``N m``, ``N s/m``, ``kg m^2``, ``1`` for a pure number.

* A state's unit follows from what the model declares: the CM position is in
  m, the heading or link angles in rad, a joint coordinate in the joint's unit
  (:class:`~snakeocp.models.layout.JointLayout`), and each velocity in that
  unit per second (:func:`state_units`).
* A coefficient's unit is the one its params class documents (``mass: ... [kg]``
  in the ``Attributes:`` section of :class:`~snakeocp.params.ComplexParams` and
  :class:`~snakeocp.params.ControlOrientedParams`), read from there so that it
  is written once (:func:`param_units`).
* :func:`provenance` gives what a result file records about how it was made:
  the package and CasADi versions, the time and, when known, the command.
"""

from __future__ import annotations

import datetime
import re
import shlex
import sys
from functools import lru_cache

import casadi as ca

from .params import params_class

__all__ = ["csv_header", "param_units", "provenance", "split_csv_header", "state_units",
           "trajectory_units"]

_ENTRY = re.compile(r"^(\w+): (.*)$")
_UNIT = re.compile(r"\[([^\]]*)\]")


@lru_cache(maxsize=None)
def _documented_units(cls) -> dict[str, str]:
    """``field -> unit`` from the ``Attributes:`` section of a params class."""
    lines = (cls.__doc__ or "").splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes:")
    except StopIteration:
        return {}
    entries: dict[str, str] = {}
    indent, current = None, None
    for line in lines[start + 1:]:
        if not line.strip():
            break
        depth = len(line) - len(line.lstrip())
        m = _ENTRY.match(line.strip())
        if m and (indent is None or depth == indent):
            indent, current = depth, m.group(1)
            entries[current] = m.group(2)
        elif current is not None:                  # a continuation line
            entries[current] += " " + line.strip()
    units = {}
    for name, text in entries.items():
        found = _UNIT.search(text)
        if found:
            unit = found.group(1).strip()
            units[name] = "1" if unit in ("-", "") else unit
    return units


def param_units(model) -> tuple[str, ...]:
    """The unit of each entry of the model's coefficient vector (``param_names``
    order), as its params class documents it; ``current_x``/``current_y`` take
    the unit of ``current``.

    Args:
        model: the model (a :class:`~snakeocp.models.Model`).
    """
    documented = _documented_units(params_class(model.name))
    out = []
    for name in model.param_names:
        base = name[:-2] if name.endswith(("_x", "_y")) and name not in documented else name
        if base not in documented:
            raise ValueError(f"the {model.name} coefficients document no unit for {name!r}")
        out.append(documented[base])
    return tuple(out)


def state_units(model) -> tuple[str, ...]:
    """The unit of each state (``state_names`` order), from the model's planar and
    joint layouts: CM position m, heading or link angles rad, joint coordinates
    the joint's unit, velocities the same per second.

    Args:
        model: the model.
    """
    planar, S = model.planar, model.joint_selector
    angles = set(planar.angle_indices())
    q_units = []
    for i in range(model.n_q):
        if i in angles:
            q_units.append("rad")
        elif i in (planar.position, planar.position + 1):
            q_units.append("m")
        elif abs(S[:, i]).sum() > 0:
            q_units.append(model.joint.unit)
        else:
            raise ValueError(f"the {model.name} model's layout says nothing of the unit "
                             f"of state {model.state_names[i]!r}")
    return tuple(q_units) + tuple(f"{u}/s" for u in q_units)


def trajectory_units(model) -> dict[str, str]:
    """The units a :class:`~snakeocp.trajectory.Trajectory` of ``model`` records:
    every state and coefficient by name, and ``joint_coordinates``,
    ``joint_velocities`` and ``actuator``.

    Args:
        model: the model.
    """
    units = dict(zip(model.state_names, state_units(model)))
    units.update(zip(model.param_names, param_units(model)))
    units.update(joint_coordinates=model.joint.unit, joint_velocities=f"{model.joint.unit}/s",
                 actuator=model.joint.actuator_unit)
    return units


def csv_header(name: str, unit: str | None) -> str:
    """``"p_x [m]"``: a CSV column name with its unit (the bare name without one).

    Args:
        name: the column's name.
        unit: its unit, or None/empty.
    """
    return f"{name} [{unit}]" if unit else name


def split_csv_header(header: str) -> tuple[str, str]:
    """``"p_x [m]" -> ("p_x", "m")``; a header without a unit gives ``(header, "")``.

    Args:
        header: one column header of a CSV file snakeocp wrote.
    """
    m = re.fullmatch(r"(.*\S) \[([^\]]*)\]", header.strip())
    return (m.group(1), m.group(2)) if m else (header.strip(), "")


def _package_version() -> str:
    import importlib.metadata       # here: importing it costs more than a short run

    try:
        return importlib.metadata.version("snakeocp")
    except importlib.metadata.PackageNotFoundError:       # a source tree, not installed
        return "unknown"


def _command() -> str | None:
    """The command line of this process, when it is one (not an interactive session)."""
    argv = list(sys.argv)
    if not argv or argv[0] in ("", "-c"):
        return None
    if argv[0].endswith(("snakeocp", "snakeocp/__main__.py")):
        argv[0] = "snakeocp"
    return shlex.join(argv)


def provenance(command: str | None = None) -> dict[str, str]:
    """What a result file records about how it was made.

    Keys: ``snakeocp_version``, ``casadi_version``, ``date_created`` (UTC, ISO 8601),
    ``command`` (the given one, else this process's command line when it is one;
    left out when unknown), and CF's ``source`` and ``history``.

    Args:
        command: the command that made the file, if the caller knows it better than
            ``sys.argv`` does.
    """
    now = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    stamp = now.isoformat().replace("+00:00", "Z")
    version = _package_version()
    casadi_version = ca.__version__          # type: ignore[attr-defined]  # (not in its stub)
    out = {"snakeocp_version": version, "casadi_version": casadi_version,
           "date_created": stamp,
           "source": f"snakeocp {version} (CasADi {casadi_version})"}
    command = command if command is not None else _command()
    if command:
        out["command"] = command
        out["history"] = f"{stamp}: {command}"
    return out
