"""The two snake-robot models, each a :class:`Model` of CasADi Functions."""

from typing import Callable

from ..params import PARAMS_CLASSES, canonical_model_name, paper_params
from .base import Model
from .complex import complex_model
from .control_oriented import control_oriented_model
from .layout import PRISMATIC, REVOLUTE, JointLayout, PlanarLayout

__all__ = ["Model", "complex_model", "control_oriented_model", "make_model", "cached_model",
           "joint_layout",
           "JointLayout", "PlanarLayout", "REVOLUTE", "PRISMATIC"]

_CACHED: dict = {}


def make_model(name: str, params=None, **options) -> Model:
    """Build a model by name: ``"complex"`` or ``"control-oriented"``.

    The symbolic graph depends only on the name, the number of links and the
    structural options; it is read from the disk cache of :mod:`snakeocp.compiled`
    when this version of the package built it before (bit-identical Functions),
    and built and stored otherwise. ``params`` sets the model's preset.

    Args:
        name: the model's name (aliases as in :func:`snakeocp.params.canonical_model_name`).
        params: its coefficients (None: the paper's preset).
        **options: the builder's structural options (e.g. ``quadratic_drag``).
    """
    key = canonical_model_name(name)
    builder: Callable[..., Model]
    if key == "complex":
        builder = complex_model
    elif key == "control-oriented":
        unknown = sorted(set(options) - {"current"})
        if unknown:
            raise ValueError("the control-oriented model takes only the option 'current', "
                             f"got {unknown}")
        builder = control_oriented_model
    else:
        raise ValueError(f"model must be 'complex' or 'control-oriented', got {name!r}")
    params = params if params is not None else paper_params(key, 10)
    known = tuple(PARAMS_CLASSES.values())
    if isinstance(params, (str, bytes, bool, int, float, list, tuple, dict)):
        raise TypeError(f"params must be a {PARAMS_CLASSES[key].__name__} (or None), got "
                        f"{type(params).__name__} {params!r}")
    if isinstance(params, known) and not isinstance(params, PARAMS_CLASSES[key]):
        raise TypeError(f"params must be {PARAMS_CLASSES[key].__name__} for the {key} model, "
                        f"got {type(params).__name__}")
    if not hasattr(params, "vector") or not hasattr(params, "n_links"):
        return builder(params, **options)        # the builder says what is wrong
    from .. import compiled
    from ._store import LAZY_FUNCTIONS, from_record, to_record
    from .base import STORED_GRAPH

    graph = {"model": key, "n_links": int(params.n_links), "options": sorted(options.items())}
    functions, data = compiled.load_or_build(
        f"model-{key}", graph, lambda: to_record(builder(params, **options)),
        lazy=LAZY_FUNCTIONS)
    model = from_record(functions, data, params.vector())
    if compiled.enabled():            # the graph is stored (see _store.graph_identity)
        model.cached(STORED_GRAPH, lambda: f"model-{key}-{compiled.graph_digest(graph)}")
    return model


def joint_layout(name: str) -> JointLayout:
    """What a joint coordinate of the model ``name`` is, without building the model.

    Args:
        name: the model's name (aliases as in :func:`snakeocp.params.canonical_model_name`).
    """
    key = canonical_model_name(name)
    layouts = {"complex": REVOLUTE, "control-oriented": PRISMATIC}
    if key not in layouts:
        raise ValueError(f"model must be 'complex' or 'control-oriented', got {name!r}")
    return layouts[key]


def cached_model(name: str, n_links: int, options: dict | None = None) -> Model:
    """The process-wide model of ``name`` with the paper's coefficients for
    ``n_links`` links and ``options``, built once. Its integrators are cached on
    it, so callers that pass their coefficients as ``params`` (as every simulation
    does) reuse one model and its integrators for any coefficient values.

    Args:
        name: the model's name.
        n_links: number of links N.
        options: the builder's structural options.
    """
    options = dict(options or {})
    key = (canonical_model_name(name) or name, int(n_links), tuple(sorted(options.items())))
    m = _CACHED.get(key)
    if m is None:
        m = make_model(key[0], paper_params(key[0], int(n_links)), **options)
        _CACHED[key] = m
    return m
