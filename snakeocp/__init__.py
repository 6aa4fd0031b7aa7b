"""snakeocp: modelling, analysis and optimal control of underwater snake robots."""

from .models import Model, complex_model, control_oriented_model, make_model
from .params import ComplexParams, ControlOrientedParams, EllipticLink

__all__ = ["Model", "complex_model", "control_oriented_model", "make_model",
           "ComplexParams", "ControlOrientedParams", "EllipticLink"]
__version__ = "0.1.0"
