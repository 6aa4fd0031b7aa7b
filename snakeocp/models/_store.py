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


def from_record(functions: dict, data: dict, default_params) -> Model:
    """The model of :func:`to_record`'s output, with ``default_params`` as its preset."""
    kwargs = dict(functions)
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
    return Model(**kwargs, default_params=np.asarray(default_params, dtype=float))
