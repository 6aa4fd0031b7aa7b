"""The two snake-robot models, each a :class:`Model` of CasADi Functions."""

from .base import Model
from .complex import complex_model
from .control_oriented import control_oriented_model

__all__ = ["Model", "complex_model", "control_oriented_model", "make_model"]


def make_model(name: str, params=None, **options) -> Model:
    """Build a model by name: ``"complex"`` or ``"control-oriented"``."""
    key = name.replace("_", "-").lower()
    if key == "complex":
        return complex_model(params, **options)
    if key in ("control-oriented", "control", "co"):
        if options:
            raise ValueError(f"the control-oriented model takes no options, got {sorted(options)}")
        return control_oriented_model(params)
    raise ValueError(f"model must be 'complex' or 'control-oriented', got {name!r}")
