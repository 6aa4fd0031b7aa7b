"""A built :class:`Model` as a record for the disk cache, and back.

Building a model's symbolic graph (SX expressions, the mass-matrix solve, the
computed torque) costs far more than reading its serialised Functions, so
:func:`snakeocp.models.make_model` keeps each graph in the cache of
:mod:`snakeocp.compiled`, keyed by the model's name, link count and structural
options and by the package's source. Only the graph is stored: the numeric
preset (``default_params``) is always the caller's.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from .base import Model
from .layout import JointLayout, PlanarLayout

_LAYOUTS = {"joint": JointLayout, "planar": PlanarLayout}


def to_record(model: Model) -> tuple[dict, dict]:
    """``(functions, data)``: the model's CasADi Functions and everything else as JSON."""
    functions: dict = {}
    data: dict = {}
    for f in dataclasses.fields(model):
        if f.name in ("_cache", "default_params"):
            continue
        value = getattr(model, f.name)
        if isinstance(value, ca.Function):
            functions[f.name] = value
        elif f.name in _LAYOUTS:
            data[f.name] = dataclasses.asdict(value)
        elif isinstance(value, np.ndarray):
            data[f.name] = {"ndarray": value.tolist()}
        else:
            data[f.name] = list(value) if isinstance(value, tuple) else value
    return functions, data


#: the Functions of a model read back from the cache, each deserialised when first
#: asked for (the complex model's take 37 ms; a warm DOP853 simulation, whose
#: libraries are found by the graph's identity, asks for none of them)
LAZY_FUNCTIONS = ("residual", "ode", "kinematics", "mass_matrix", "bias", "input_matrix",
                  "computed_torque", "outputs", "energy")


class _StoredModel(Model):
    """A :class:`Model` read from the cache whose :data:`LAZY_FUNCTIONS` are
    deserialised on first access (``__getattr__`` runs only for an attribute that
    is not set yet)."""

    def __getattr__(self, name):
        deferred = self.__dict__.get("_deferred")
        if deferred is not None and name in deferred:
            value = deferred[name].load()
            object.__setattr__(self, name, value)
            del deferred[name]
            return value
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


def from_record(functions: dict, data: dict, default_params) -> Model:
    """The model of :func:`to_record`'s output, with ``default_params`` as its preset
    (Functions given as :class:`~snakeocp.compiled.graphs.DeferredFunction` are
    deserialised when first used)."""
    deferred = {k: v for k, v in functions.items() if not isinstance(v, ca.Function)}
    kwargs: dict[str, Any] = {k: (None if k in deferred else v) for k, v in functions.items()}
    for f in dataclasses.fields(Model):
        if f.name not in data:
            continue
        value = data[f.name]
        if f.name in _LAYOUTS:
            value = _LAYOUTS[f.name](**{k: tuple(v) if isinstance(v, list) else v
                                        for k, v in value.items()})
        elif isinstance(value, dict) and "ndarray" in value:
            value = np.asarray(value["ndarray"], dtype=float)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[f.name] = value
    params = np.asarray(default_params, dtype=float)
    if not deferred:
        return Model(**kwargs, default_params=params)
    model = _StoredModel(**kwargs, default_params=params)
    for name in deferred:
        object.__delattr__(model, name)
    object.__setattr__(model, "_deferred", deferred)
    return model


def graph_identity(model: Model, what: str) -> str | None:
    """What identifies the Function ``what`` derived from ``model``'s graph
    (:meth:`Model.graph_identity`); None for a model not made by
    :func:`snakeocp.models.make_model` with compilation on.

    Args:
        model: the model.
        what: how the Function is derived, unique among the model's Functions
            (``"closed_loop acceleration u"``).
    """
    return model.graph_identity(what)
