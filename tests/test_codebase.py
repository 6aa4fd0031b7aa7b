"""Tests of the codebase itself (as python-control's ``doctest``/``docstrings`` checks).

Each check walks the package's source with :mod:`ast` (nothing is imported) and
collects its violations as short strings (``module:function`` or ``module``):
(a) every public parameter documented in an ``Args:`` section; (b) no import
cycle and no import of a higher layer (:data:`LAYERS`); (c) no private name used
across modules; (d) no test of a model's name or joint unit outside ``models/``;
(e) no Function output picked by position; (f) no module over
:data:`MAX_MODULE_LINES` lines, no function over :data:`MAX_FUNCTION_LINES`.
Each check has an explicit allowlist next to it, for a violation that must stay
for a while (say why in a comment, with the owner of the file); every list is
empty today. A check fails on

* a violation that is not in its allowlist (new code must follow the rule), and
* an allowlist entry that is no longer a violation (the list can only shrink:
  delete the entry when the file is fixed).
"""

from __future__ import annotations

import ast
import re
import textwrap
from functools import lru_cache
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "snakeocp"

MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80


# --------------------------------------------------------------------------- source


@lru_cache(maxsize=None)
def modules() -> dict[str, tuple[Path, ast.Module]]:
    """Every module of the package: dotted name -> (path, parsed tree)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = (path, ast.parse(path.read_text(), filename=str(path)))
    return out


def fake_package(sources: dict[str, str]) -> dict[str, tuple[Path, ast.Module]]:
    """A made-up package in the layout of :func:`modules`, for the negative
    controls: ``{"snakeocp.a": source, "snakeocp.pkg.__init__": source, ...}``."""
    out = {}
    for name, src in sources.items():
        path = Path("/nonexistent", *name.split(".")).with_suffix(".py")
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        out[name] = (path, ast.parse(textwrap.dedent(src)))
    return out


def short(module: str) -> str:
    """``snakeocp.ocp.solve`` -> ``ocp/solve`` (how the allowlists name modules)."""
    parts = module.split(".")[1:]
    return "/".join(parts) if parts else "__init__"


def is_package(module: str, mods) -> bool:
    return mods[module][0].name == "__init__.py"


def functions(tree: ast.AST, prefix: str = ""):
    """``(qualified name, node, enclosing class or None)`` of every function and
    method, nested ones included (``outer.<locals>.inner`` is named ``outer.inner``)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            name = prefix + node.name
            yield name, node, None
            for sub in functions(node, name + "."):
                yield sub
        elif isinstance(node, ast.ClassDef):
            for name, fn, cls in functions(node, prefix + node.name + "."):
                yield name, fn, node if cls is None and fn in node.body else cls


def covered(violation: str, allowed: set[str]) -> bool:
    """Whether an allowlist names ``violation`` itself or its module."""
    return violation in allowed or violation.split(":")[0] in allowed


def check_allowlist(found, allowed: set[str], what: str) -> None:
    """Fail on violations the allowlist does not name and on entries that name none.

    ``found`` is a set of violations or a dict violation -> detail (shown in the
    message); an allowlist entry is a violation or a whole module.
    """
    details = found if isinstance(found, dict) else dict.fromkeys(found, "")
    new = sorted(k for k in details if not covered(k, allowed))
    stale = sorted(e for e in allowed if not any(k == e or k.split(":")[0] == e
                                                  for k in details))
    msg = []
    if new:
        msg.append(f"{what}: new violations (fix them; do not extend the allowlist):\n  "
                   + "\n  ".join(f"{k} {details[k]}".rstrip() for k in new))
    if stale:
        msg.append(f"{what}: allowlist entries no longer violated (delete them from "
                   f"tests/test_codebase.py):\n  " + "\n  ".join(stale))
    assert not msg, "\n".join(msg)


# ------------------------------------------------------------ (a) documented parameters

ARG_SECTIONS = ("Args:", "Arguments:", "Parameters:")
SECTION = re.compile(r"^[A-Z][A-Za-z ]*:$")       # "Returns:", "Raises:", "Attributes:" ...


def documented_names(doc: str | None) -> set[str]:
    """Parameter names documented in the ``Args:`` section of a docstring.

    The package writes Google-style sections::

        Args:
            name: what it is.
            rtol, atol: integrator tolerances.
            t_start, t_end: ...
            **options: ...

    An item is a line one level deeper than ``Args:`` whose text before the
    first ``:`` is a comma-separated list of identifiers (``*``/``**`` and a
    ``(type)`` allowed); deeper lines continue the item.
    """
    if not doc:
        return set()
    names: set[str] = set()
    lines = doc.expandtabs().splitlines()
    i = 0
    while i < len(lines):
        head = lines[i].strip()
        if head not in ARG_SECTIONS:
            i += 1
            continue
        indent = len(lines[i]) - len(lines[i].lstrip())
        item_indent = None
        i += 1
        while i < len(lines):
            line = lines[i]
            if not line.strip():
                i += 1
                continue
            ind = len(line) - len(line.lstrip())
            if ind <= indent or (ind == indent and SECTION.match(line.strip())):
                break
            if item_indent is None:
                item_indent = ind
            if ind == item_indent:
                key = line.strip().split(":", 1)[0]
                key = re.sub(r"\s*\([^)]*\)\s*$", "", key)          # "name (float)"
                for part in key.split(","):
                    part = part.strip().lstrip("*")
                    if part.isidentifier():
                        names.add(part)
            i += 1
    return names


def parameters(fn: ast.FunctionDef, method: bool) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    if method and names and names[0] in ("self", "cls"):
        names = names[1:]
    if a.vararg:
        names.append(a.vararg.arg)
    if a.kwarg:
        names.append(a.kwarg.arg)
    return names


def decorator_names(fn) -> set[str]:
    out = set()
    for d in fn.decorator_list:
        d = d.func if isinstance(d, ast.Call) else d
        out.add(d.attr if isinstance(d, ast.Attribute) else getattr(d, "id", ""))
    return out


def undocumented_parameters(mods=None) -> dict[str, list[str]]:
    """``module:function`` -> parameters that its docstring does not document.

    Public means: in a module none of whose dotted parts starts with ``_``, a
    top-level function or a method of a top-level class, neither name starting
    with ``_``; ``__init__`` counts as public and may be documented in the
    class docstring (as the package does). Properties and setters (no
    parameters to speak of), ``typing.overload`` stubs and nested functions are
    not checked.
    """
    out = {}
    for mod, (path, tree) in (mods or modules()).items():
        if any(part.startswith("_") for part in mod.split(".")):
            continue
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                todo = [(node.name, node, None)]
            elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                todo = [(f"{node.name}.{fn.name}", fn, node) for fn in node.body
                        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))]
            else:
                continue
            for name, fn, cls in todo:
                if fn.name.startswith("_") and fn.name != "__init__":
                    continue
                if decorator_names(fn) & {"property", "setter", "overload", "cached_property"}:
                    continue
                params = parameters(fn, method=cls is not None
                                    and "staticmethod" not in decorator_names(fn))
                if not params:
                    continue
                doc = documented_names(ast.get_docstring(fn))
                if fn.name == "__init__":
                    doc |= documented_names(ast.get_docstring(cls))
                missing = [p for p in params if p not in doc]
                if missing:
                    out[f"{short(mod)}:{name}"] = missing
    return out


#: Public functions whose docstrings do not yet document every parameter
#: (``module:function``, or ``module`` for all of a module's functions).
UNDOCUMENTED_ALLOWED: set[str] = set()


def test_documented_parameters_parser_reads_the_package_style():
    doc = """Summary.

    Args:
        model: a model.
        rtol, atol: tolerances, which
            continue: on the next line.
        t_start (float): the start.
        **options: more.

    Returns:
        x: not a parameter.
    """
    assert documented_names(doc) == {"model", "rtol", "atol", "t_start", "options"}
    assert documented_names("No sections; ``model`` mentioned in prose.") == set()


def test_every_public_function_documents_its_parameters():
    check_allowlist(undocumented_parameters(), UNDOCUMENTED_ALLOWED,
                    "undocumented parameters (add them to the docstring's Args: section)")


# --------------------------------------------------------------------- (b) import cycles


def _resolve(module: str, node: ast.ImportFrom, mods) -> str:
    if node.level == 0:
        return node.module or ""
    package = module if is_package(module, mods) else module.rsplit(".", 1)[0]
    base = package.split(".")
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _type_checking_only(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every import statement, at any depth, except those under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _type_checking_only(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def imported(module: str, tree: ast.AST, mods):
    """``(target module, imported name or None, node)`` for the package modules that
    ``module`` imports. ``from pkg import name`` imports the module ``pkg.name``
    when that is a module of the package, otherwise (a name defined in ``pkg``)
    the module ``pkg``; ``import a.b`` imports ``a.b``."""
    for node in _imports(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                name = alias.name
                while name and name not in mods:
                    name = name.rpartition(".")[0]
                if name:
                    yield name, None, node
            continue
        target = _resolve(module, node, mods)
        if target not in mods:
            continue
        for alias in node.names:
            sub = f"{target}.{alias.name}"
            yield (sub, None, node) if sub in mods else (target, alias.name, node)


def import_graph(mods=None) -> dict[str, set[str]]:
    """module -> package modules it imports, function-level imports included.

    An import inside a function runs later than one at the top of a module, so
    it does not fail at import time; but a deferred import that closes a circle
    only hides the circle (each module still needs the other), so it counts as
    an edge here like any other. Imports under ``if TYPE_CHECKING:`` never run
    and are left out.
    """
    mods = mods or modules()
    graph = {}
    for mod, (_, tree) in mods.items():
        graph[mod] = {t for t, _, _ in imported(mod, tree, mods) if t != mod}
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def import_cycles(mods=None) -> set[str]:
    return {" <-> ".join(short(m) for m in comp)
            for comp in strongly_connected(import_graph(mods))}


#: Groups of modules that import each other (a strongly connected component of
#: the import graph, named by its sorted members).
IMPORT_CYCLES_ALLOWED: set[str] = set()       # none left (plotting <-> animation: geometry.py)


def test_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert strongly_connected(graph) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    check_allowlist(import_cycles(), IMPORT_CYCLES_ALLOWED, "import cycles")


#: the package's layers, lowest first (docs/architecture.md): a module imports only
#: modules of its own layer or below, never the layers above it (a module is placed
#: by the first part of its path, e.g. ``ocp/solve`` by ``ocp``)
LAYERS = {
    "foundation": ("_json", "status", "params", "kinematics", "batch", "compiled",
                   "trajectory", "geometry", "metrics", "units", "_repr", "validity",
                   "progress"),
    "models": ("__init__", "models", "coefficients", "control_systems"),
    "gaits and controllers": ("gaits",),
    "closed loop": ("closedloop",),
    "simulation": ("simulate", "sampling", "scenarios", "reports"),
    "methods": ("analysis", "ocp", "calibration", "sweeps", "nlp", "reproduce", "guidance", "mpc",
                "plotting", "animation"),
    "command line": ("cli", "__main__"),
}


def layer_of(module: str) -> int:
    head = short(module).split("/")[0]
    for k, members in enumerate(LAYERS.values()):
        if head in members:
            return k
    raise KeyError(f"module {short(module)} is in no layer of LAYERS (add it)")


def upward_imports(mods=None) -> set[str]:
    """``importer -> imported`` for every import of a module in a higher layer."""
    graph = import_graph(mods)
    return {f"{short(m)} -> {short(t)}" for m, targets in graph.items() for t in targets
            if layer_of(t) > layer_of(m)}


def test_every_module_is_in_a_layer():
    for mod in modules():
        layer_of(mod)


def test_no_module_imports_a_higher_layer():
    assert upward_imports() == set(), (
        "imports that reach up a layer (move the code down, or the import up): "
        f"{sorted(upward_imports())}")


# ---------------------------------------------------------- (c) private names across modules


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(mods=None) -> set[str]:
    """``importer:_name`` for every private name one module takes from another.

    Caught: ``from .mod import _name`` (a name that is not itself a module; a
    private *module* such as ``snakeocp/_json.py`` may be imported, and its
    public names used, by any module of the package) and ``mod._name`` where
    ``mod`` is bound by an import to another module of the package.
    """
    out = set()
    mods = mods or modules()
    for mod, (_, tree) in mods.items():
        bound = {}                                   # local name -> imported module
        for target, name, node in imported(mod, tree, mods):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.asname and alias.name in mods:
                        bound[alias.asname] = alias.name
                continue
            for alias in node.names:
                if name is None and f"{target}" in mods and target.endswith("." + alias.name):
                    bound[alias.asname or alias.name] = target
                elif name == alias.name and _is_private(name):
                    out.add(f"{short(mod)}:{name}")
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in bound and bound[node.value.id] != mod
                    and _is_private(node.attr)):
                out.add(f"{short(mod)}:{node.attr}")
    return out


#: ``importer:_name``: a module using another module's private name.
PRIVATE_IMPORTS_ALLOWED: set[str] = set()


def test_no_private_names_across_modules():
    check_allowlist(private_imports(), PRIVATE_IMPORTS_ALLOWED, "private names imported")


# ------------------------------------------------------ (d) model identity outside models/

MODEL_NAMES = {"complex", "control-oriented", "control_oriented"}


def _identity_test(node: ast.Compare) -> bool:
    for side in [node.left, *node.comparators]:
        if isinstance(side, ast.Attribute):
            if side.attr == "joint_unit":
                return True
            if side.attr == "name" and ast.unparse(side.value).endswith("model"):
                return True
        if isinstance(side, ast.Constant) and side.value in MODEL_NAMES:
            return True
        if isinstance(side, (ast.Tuple, ast.List, ast.Set)) and any(
                isinstance(e, ast.Constant) and e.value in MODEL_NAMES for e in side.elts):
            return True
    return False


def _enclosing(tree: ast.AST):
    """``(node, qualified name of the innermost function or class holding it)``."""
    def walk(node, name):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = f"{name}.{child.name}" if name != "<module>" else child.name
                yield child, name
                yield from walk(child, inner)
            else:
                yield child, name
                yield from walk(child, name)
    yield from walk(tree, "<module>")


def model_identity_tests(mods=None) -> set[str]:
    """``module:function`` that branches on what a model is rather than on what it
    declares: a comparison involving ``<...>model.name``, ``.joint_unit`` or a model
    name literal (``"complex"``, ``"control-oriented"``), or any use of the name
    ``is_complex``. ``snakeocp/models/`` (where the models are defined and built by
    name) is exempt."""
    out = set()
    for mod, (_, tree) in (mods or modules()).items():
        if mod == "snakeocp.models" or mod.startswith("snakeocp.models."):
            continue
        for node, where in _enclosing(tree):
            hit = isinstance(node, ast.Compare) and _identity_test(node)
            hit |= isinstance(node, ast.Name) and node.id == "is_complex"
            hit |= isinstance(node, ast.Attribute) and node.attr == "is_complex"
            hit |= isinstance(node, ast.arg) and node.arg == "is_complex"
            hit |= isinstance(node, ast.keyword) and node.arg == "is_complex"
            if hit:
                out.add(f"{short(mod)}:{where}")
    return out


#: ``module:function`` deciding by the model's name or joint unit.
MODEL_IDENTITY_ALLOWED: set[str] = set()


def test_no_model_identity_tests_outside_models():
    check_allowlist(model_identity_tests(), MODEL_IDENTITY_ALLOWED,
                    "model name / joint unit tests outside models/ (use what the model "
                    "declares)")


# ------------------------------------------------- (e) model Function outputs by position

#: the Model's Functions with more than one output (a single-output Function
#: returns one matrix, and indexing it picks an entry, not an output)
MULTI_OUTPUT = {"outputs", "computed_torque"}


def _positional_index(node: ast.Subscript) -> bool:
    """Any index but a string: ``[3]``, ``[-1]``, ``[k]``, ``[INDEX["heading"]]``
    (a list of outputs can only be indexed by position; ``F.call({...})`` returns a
    dict, indexed by name)."""
    s = node.slice
    return not (isinstance(s, ast.Constant) and isinstance(s.value, str))


def _output_call(node: ast.AST, fn_names: set[str]) -> bool:
    """A call that returns a list of outputs: ``<...>.outputs(...)``,
    ``<...>.computed_torque(...)``, ``F.call(...)`` on any Function, or a call of a
    local name bound to one of the model's multi-output Functions."""
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Attribute) and (f.attr in MULTI_OUTPUT or f.attr == "call"):
        return True
    return isinstance(f, ast.Name) and f.id in fn_names


def positional_outputs(mods=None) -> set[str]:
    """``module:function`` that picks a Function output by its position.

    Within each function (and at module level): ``model.outputs(x, u, p)[3]``,
    ``F.call([...])[0]``, and ``outs[1]`` or ``outs[INDEX["heading"]]`` where
    ``outs`` was assigned from such a call, or where ``f = model.outputs`` and
    ``outs = f(...)``. Not caught: outputs that travel through containers,
    attributes or other functions before being indexed, the results of mapped or
    batched copies of a Function (``F.map(k)(...)[0]``: a single-output Function
    returns a matrix, and the scan cannot tell which), and tuple unpacking
    (which names every output and is fine).
    """
    out = set()
    for mod, (_, tree) in (mods or modules()).items():
        scopes = [("<module>", tree)] + [(n, f) for n, f, _ in functions(tree)]
        for where, scope in scopes:
            body = list(ast.walk(scope)) if where != "<module>" else [
                n for stmt in tree.body
                if not isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                for n in ast.walk(stmt)]
            fn_names, results = set(), set()
            for node in body:
                if isinstance(node, ast.Assign) and len(node.targets) == 1 \
                        and isinstance(node.targets[0], ast.Name):
                    v, name = node.value, node.targets[0].id
                    if isinstance(v, ast.Attribute) and v.attr in MULTI_OUTPUT:
                        fn_names.add(name)
            for node in body:
                if isinstance(node, ast.Assign) and len(node.targets) == 1 \
                        and isinstance(node.targets[0], ast.Name) \
                        and _output_call(node.value, fn_names):
                    results.add(node.targets[0].id)
            for node in body:
                if isinstance(node, ast.Subscript) and _positional_index(node) and (
                        _output_call(node.value, fn_names)
                        or (isinstance(node.value, ast.Name) and node.value.id in results)):
                    out.add(f"{short(mod)}:{where}")
    return out


#: ``module:function`` indexing a Function's outputs by position.
POSITIONAL_OUTPUTS_ALLOWED: set[str] = set()


def test_no_function_outputs_picked_by_position():
    check_allowlist(positional_outputs(), POSITIONAL_OUTPUTS_ALLOWED,
                    "Function outputs picked by position (use the output's name)")


# ------------------------------------------------------------------ (f) size of the pieces


def long_modules(mods=None) -> dict[str, int]:
    out = {}
    for mod, (path, tree) in (mods or modules()).items():
        n = (len(path.read_text().splitlines()) if path.is_file() else
             max((getattr(node, "end_lineno", 0) or 0 for node in ast.walk(tree)), default=0))
        if n > MAX_MODULE_LINES:
            out[short(mod)] = n
    return out


def long_functions(mods=None) -> dict[str, int]:
    """``module:function`` -> lines from ``def`` to the last line of the body
    (decorators and the docstring included), nested functions on their own and
    inside the function that holds them."""
    out = {}
    for mod, (_, tree) in (mods or modules()).items():
        for name, fn, _ in functions(tree):
            n = fn.end_lineno - fn.lineno + 1
            if n > MAX_FUNCTION_LINES:
                out[f"{short(mod)}:{name}"] = n
    return out


#: modules over MAX_MODULE_LINES lines
LONG_MODULES_ALLOWED: set[str] = set()

#: functions over MAX_FUNCTION_LINES lines
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def test_no_module_too_long():
    check_allowlist(long_modules(), LONG_MODULES_ALLOWED,
                    f"modules over {MAX_MODULE_LINES} lines")


def test_no_function_too_long():
    check_allowlist(long_functions(), LONG_FUNCTIONS_ALLOWED,
                    f"functions over {MAX_FUNCTION_LINES} lines")


# ------------------------------------------------- negative controls: each check can fail


def test_checks_find_planted_violations():
    """Every check, run on a small made-up package with one violation of each kind,
    reports exactly that violation (and leaves the clean code alone)."""
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    mods = fake_package({
        "snakeocp.__init__": "from .a import f\n",
        "snakeocp.a": """
            from . import b
            from .b import _helper, public
            from ._priv import tool


            def f(model, rtol, atol):
                \"\"\"Documented in part.

                Args:
                    model: a model.
                    rtol: tolerance.
                \"\"\"
                if model.name == "complex":
                    pass
                outs = model.outputs(1, 2, 3)
                return outs[3], b._inner(), model.computed_torque(1, 2, 3)[1]


            def g(model):
                \"\"\"Fine.

                Args:
                    model: the model, with its ``joint_unit``.
                \"\"\"
                heading = model.outputs(x=1, u=2, p=3)["heading"]
                first, *rest = model.outputs(1, 2, 3)
                return heading, first, rest
            """,
        "snakeocp.b": ("def public():\n    from .a import g\n    return g\n\n\n"
                       "def _helper():\n    pass\n\n\n"
                       f"def long():\n{body}\n"),
        "snakeocp._priv": "def tool():\n    pass\n",
        "snakeocp.models.__init__": "def make(name):\n    return name == 'complex'\n",
    })
    assert undocumented_parameters(mods) == {"a:f": ["atol"], "models:make": ["name"]}
    assert import_cycles(mods) == {"a <-> b"}
    assert private_imports(mods) == {"a:_helper", "a:_inner"}
    assert model_identity_tests(mods) == {"a:f"}
    assert positional_outputs(mods) == {"a:f"}
    assert long_functions(mods) == {"b:long": MAX_FUNCTION_LINES + 1}
    long_module = fake_package({"snakeocp.c": "x = 1\n" * (MAX_MODULE_LINES + 1)})
    assert long_modules(long_module) == {"c": MAX_MODULE_LINES + 1}
    assert long_modules(mods) == {}
    upward = fake_package({"snakeocp.params": "from .simulate import simulate\n",
                           "snakeocp.simulate": "from .params import x\n"})
    assert upward_imports(upward) == {"params -> simulate"}


def test_allowlists_can_only_shrink():
    check_allowlist({"m:f"}, {"m:f"}, "ok")
    check_allowlist({"m:f", "m:g"}, {"m"}, "a whole module")
    with pytest.raises(AssertionError, match="new violations"):
        check_allowlist({"m:f", "n:g"}, {"m:f"}, "new")
    with pytest.raises(AssertionError, match="no longer violated"):
        check_allowlist({"m:f"}, {"m:f", "n"}, "stale")
