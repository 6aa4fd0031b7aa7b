"""The compiled-Function disk cache: same numbers as the VM, one compile per entry,
damaged entries rebuilt, a working fallback without a compiler."""

import json
from pathlib import Path
import os
import subprocess
import sys
import textwrap
import warnings

import casadi as ca
import numpy as np
import pytest

from snakeocp import compiled
from snakeocp.compiled import _common

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")


def _function(name="f_test", scale=1.0):
    x = ca.SX.sym("x", 4)
    p = ca.SX.sym("p", 2)
    y = ca.vertcat(ca.sin(x[0]) * x[1] + p[0] * x[2] ** 3,
                   ca.exp(-x[3] ** 2) * p[1] + scale * ca.sqrt(1 + x[0] ** 2),
                   ca.atan2(x[1], 1 + x[2] ** 2) * x[3])
    return ca.Function(name, [x, p], [y], ["x", "p"], ["y"])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SNAKEOCP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SNAKEOCP_NO_COMPILE", raising=False)
    monkeypatch.delenv("SNAKEOCP_CC", raising=False)
    compiled.set_enabled(None)
    compiled.REPORTS.clear()
    yield tmp_path / "cache"
    compiled.set_enabled(None)


def test_compiled_agrees_with_vm_and_its_jacobian(cache):
    f = _function()
    g = compiled.compile_function(f)
    assert g.class_name() == "External"
    assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
    rng = np.random.default_rng(1)
    X, P = ca.MX.sym("X", 4), ca.MX.sym("P", 2)
    jac_vm = ca.Function("jv", [X, P], [ca.jacobian(f(X, P), X)])
    jac_cc = ca.Function("jc", [X, P], [ca.jacobian(g(X, P), X)])
    for _ in range(20):
        x, p = rng.normal(size=4), rng.normal(size=2)
        a, b = np.array(f(x, p)), np.array(g(x, p))
        assert np.allclose(a, b, rtol=1e-12, atol=0)
        ja, jb = np.array(jac_vm(x, p)), np.array(jac_cc(x, p))
        assert np.allclose(ja, jb, rtol=1e-12, atol=1e-15)


def test_second_use_loads_and_a_changed_function_gets_its_own_entry(cache):
    compiled.compile_function(_function())
    compiled.compile_function(_function())
    compiled.compile_function(_function(scale=2.0))
    assert [r.action for r in compiled.REPORTS] == ["compiled", "loaded", "compiled"]
    assert compiled.cache_info()["entries"] == 2
    assert all(row["valid"] for row in compiled.cache_info()["functions"])


@pytest.mark.parametrize("damage", ["truncate", "flip", "meta"])
def test_damaged_entry_is_rebuilt_not_loaded(cache, damage):
    f = _function()
    compiled.compile_function(f)
    lib = next(cache.glob("*.so"))
    meta = lib.with_suffix(".json")
    data = bytearray(lib.read_bytes())
    if damage == "truncate":
        lib.write_bytes(bytes(data[: len(data) // 3]))
    elif damage == "flip":
        data[len(data) // 2] ^= 0xFF
        lib.write_bytes(bytes(data))
    else:
        meta.write_text("{not json")
    assert not compiled.cache_info()["functions"][0]["valid"] or damage == "meta"
    g = compiled.compile_function(f)
    assert compiled.REPORTS[-1].action == "compiled"
    assert json.loads(meta.read_text())["sha256"] == _common.sha256_file(lib)
    x, p = np.arange(4.0), np.array([0.5, -0.25])
    assert np.allclose(np.array(g(x, p)), np.array(f(x, p)), rtol=1e-12)


def test_no_compiler_falls_back_to_the_vm_with_one_notice(cache, monkeypatch):
    monkeypatch.setenv("SNAKEOCP_CC", "no-such-compiler-xyz")
    monkeypatch.setitem(_common.STATE, "noticed", False)
    f = _function()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g1 = compiled.compile_function(f)
        g2 = compiled.compile_function(_function(scale=3.0))
    assert g1 is f and g2.class_name() != "External"
    notices = [w for w in caught if issubclass(w.category, compiled.CompileNotice)]
    assert len(notices) == 1 and "no C compiler" in str(notices[0].message)
    assert [r.action for r in compiled.REPORTS] == ["vm", "vm"]


def test_switched_off_returns_the_function_silently(cache, monkeypatch):
    monkeypatch.setenv("SNAKEOCP_NO_COMPILE", "1")
    f = _function()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.compile_function(f) is f
    assert not cache.exists()


def test_four_processes_build_one_entry_once(cache):
    script = textwrap.dedent("""
        import json, sys
        import casadi as ca
        from snakeocp import compiled
        sys.path.insert(0, sys.argv[1])
        from test_compiled import _function
        g = compiled.compile_function(_function("f_race"))
        print(json.dumps({"action": compiled.REPORTS[-1].action,
                          "y": [float(v) for v in
                                ca.DM(g([1, 2, 3, 4], [0.5, 0.5])).full().ravel()]}))
    """)
    here = str(__import__("pathlib").Path(__file__).parent)
    procs = [subprocess.Popen([sys.executable, "-c", script, here], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(4)]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        results.append(json.loads(out))
    assert sorted(r["action"] for r in results) == ["compiled", "loaded", "loaded", "loaded"]
    assert all(r["y"] == results[0]["y"] for r in results)
    info = compiled.cache_info()
    assert info["entries"] == 1 and info["functions"][0]["valid"]
    assert not list(cache.glob(".build-*"))


def test_clear_cache_removes_the_entries(cache):
    compiled.compile_function(_function())
    assert compiled.clear_cache() == 3          # .so, .json, .lock
    assert compiled.cache_info()["entries"] == 0


def test_cache_command_lists_and_clears(cache, capsys):
    from snakeocp.cli import main

    compiled.compile_function(_function())
    assert main(["cache", "info", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["entries"] == 1 and report["functions"][0]["function"] == "f_test"
    assert report["folder"] == str(cache)
    assert main(["cache", "clear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["removed_files"] == 3
    assert compiled.cache_info()["entries"] == 0


def test_version_flag(capsys):
    from snakeocp import __version__
    from snakeocp.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and __version__ in capsys.readouterr().out


def test_stored_graphs_are_built_once_and_rebuilt_when_damaged(cache):
    calls = []

    def build():
        calls.append(1)
        return {"f": _function()}, {"n": 4, "names": ["a", "b"]}

    fns, data = compiled.load_or_build("demo", {"n": 4}, build)
    again, data2 = compiled.load_or_build("demo", {"n": 4}, build)
    assert len(calls) == 1 and data2 == data == {"n": 4, "names": ["a", "b"]}
    x, p = np.array([0.1, 0.2, -0.3, 0.4]), np.array([1.5, -2.0])
    assert np.array_equal(np.array(again["f"](x, p)), np.array(fns["f"](x, p)))
    assert again["f"].name_in() == ["x", "p"]
    (path,) = cache.glob("demo-*.graph")                     # the entry of n = 4
    compiled.load_or_build("demo", {"n": 5}, build)          # another key: built
    assert len(calls) == 2
    path.write_text(path.read_text()[:1000])                 # damaged: rebuilt
    compiled.load_or_build("demo", {"n": 4}, build)
    assert len(calls) == 3 and compiled.cache_info()["graphs"] == 2


@pytest.mark.parametrize("damaged", ["f", "g"])
def test_a_stored_graph_with_a_damaged_body_is_rebuilt_never_deserialised(cache, damaged):
    """One letter of a stored Function's serialisation changed (size and layout whole):
    the damaged Function is built anew with the whole graph, which is stored again,
    and nothing is deserialised from the damaged body: at once for a Function read
    at once (f), when first loaded for a deferred one (g, whose body is read only
    then; f stays as read)."""
    calls = []

    def build():
        calls.append(1)
        return {"f": _function(), "g": _function("g_test", 2.0)}, {"n": 4}

    from snakeocp.compiled.graphs import DeferredFunction

    fns, _ = compiled.load_or_build("demo", {"n": 4}, build, lazy=("g",))
    (path,) = cache.glob("demo-*.graph")
    raw = path.read_bytes()
    head = json.loads(raw.split(b"\n")[1])
    start, size, _ = head["functions"][damaged]
    start += len(raw) - head["size"]
    at = start + size // 2                                   # inside the damaged body
    bad = raw[:at] + (b"b" if raw[at:at + 1] == b"a" else b"a") + raw[at + 1:]
    path.write_bytes(bad)
    deserialised = []
    plain = ca.Function.deserialize

    def spy(text, *args):
        deserialised.append(text)
        return plain(text, *args)

    try:
        ca.Function.deserialize = spy
        again, _ = compiled.load_or_build("demo", {"n": 4}, build, lazy=("g",))
        assert len(calls) == (2 if damaged == "f" else 1)
        g = again["g"].load() if isinstance(again["g"], DeferredFunction) else again["g"]
    finally:
        ca.Function.deserialize = plain
    assert len(calls) == 2
    assert bad[start:start + size].decode() not in deserialised
    assert path.read_bytes() == raw                          # rebuilt and stored again
    x, p = np.array([0.1, 0.2, -0.3, 0.4]), np.array([1.5, -2.0])
    assert np.array_equal(np.array(g(x, p)), np.array(fns["g"](x, p)))
    assert np.array_equal(np.array(again["f"](x, p)), np.array(fns["f"](x, p)))


def test_a_deferred_function_whose_graph_is_gone_is_built_anew(cache):
    """The stored graph removed (``snakeocp cache clear``) after a model was read from
    it and before a deferred Function is used: that Function is built anew (the
    graph is stored again), not an error."""
    from snakeocp.compiled.graphs import DeferredFunction

    calls = []

    def build():
        calls.append(1)
        return {"f": _function(), "g": _function("g_test", 2.0)}, {}

    compiled.load_or_build("demo", {}, build, lazy=("g",))
    fns, _ = compiled.load_or_build("demo", {}, build, lazy=("g",))
    assert isinstance(fns["g"], DeferredFunction) and len(calls) == 1
    (path,) = cache.glob("demo-*.graph")
    path.unlink()
    g = fns["g"].load()
    assert len(calls) == 2 and path.exists()
    x, p = np.array([0.1, 0.2, -0.3, 0.4]), np.array([1.5, -2.0])
    assert np.array_equal(np.array(g(x, p)), np.array(_function("g_test", 2.0)(x, p)))


def test_a_deferred_function_never_loads_another_body_from_a_graph_replaced_under_it(cache):
    """Another process stores the same graph again with its Functions in another
    order after this one read the head: where the deferred g was, the new file holds
    f's body, of the same size. g is then built anew (its checksum fails), never
    deserialised from f's body."""
    from snakeocp.compiled.graphs import DeferredFunction

    calls = []

    def build():
        calls.append(1)
        return {"f": _function("f_test", 3.0), "g": _function("g_test", 4.0)}, {}

    compiled.load_or_build("demo", {}, build, lazy=("g",))
    fns, _ = compiled.load_or_build("demo", {}, build, lazy=("g",))
    assert isinstance(fns["g"], DeferredFunction) and len(calls) == 1
    (path,) = cache.glob("demo-*.graph")
    head = json.loads(path.read_bytes().split(b"\n")[1])
    assert head["functions"]["f"][1] == head["functions"]["g"][1]      # same sizes
    path.unlink()
    compiled.load_or_build("demo", {}, lambda: ({"g": _function("g_test", 4.0),
                                                 "f": _function("f_test", 3.0)}, {}), lazy=("g",))
    moved = json.loads(path.read_bytes().split(b"\n")[1])["functions"]
    assert moved["f"][0] == head["functions"]["g"][0]         # f now lies where g was
    g = fns["g"].load()
    assert len(calls) == 2 and g.name() == "g_test"
    x, p = np.array([0.1, 0.2, -0.3, 0.4]), np.array([1.5, -2.0])
    assert np.array_equal(np.array(g(x, p)), np.array(_function("g_test", 4.0)(x, p)))


def test_the_cache_keys_sha256_is_hashlibs():
    """compiled._common.sha256 (CPython's own SHA-256, so that a run does not load
    OpenSSL for hashlib) gives hashlib's digests, fed at once or in pieces."""
    import hashlib

    from snakeocp.compiled._common import sha256

    for data in (b"", b"abc", bytes(range(256)) * 1000):
        assert sha256(data).hexdigest() == hashlib.sha256(data).hexdigest()
        h = sha256()
        h.update(data[:7])
        h.update(data[7:])
        assert h.hexdigest() == hashlib.sha256(data).hexdigest()


def test_stored_graphs_off_when_compilation_is_off(cache, monkeypatch):
    monkeypatch.setenv("SNAKEOCP_NO_COMPILE", "1")
    calls = []
    for _ in range(2):
        compiled.load_or_build("demo", {}, lambda: (calls.append(1) or {}, {}))
    assert len(calls) == 2 and not cache.exists()


@pytest.mark.parametrize("name, options",
                         [("control-oriented", {}), ("complex", {"current": True})])
def test_models_read_back_from_the_cache_are_the_built_ones(cache, name, options):
    """make_model's stored graph: the same Functions (bit for bit at random
    inputs), names, layouts and the caller's preset."""
    import dataclasses

    from snakeocp.models import make_model
    from snakeocp.params import paper_params

    params = paper_params(name, 4)
    compiled.set_enabled(False)
    built = make_model(name, params, **options)
    compiled.set_enabled(True)
    first = make_model(name, params, **options)       # builds and stores
    again = make_model(name, params, **options)       # reads back
    assert len(list(cache.glob(f"model-{name}-*.graph"))) == 1
    rng = np.random.default_rng(3)
    for field in dataclasses.fields(built):
        a, b = getattr(built, field.name), getattr(again, field.name)
        if isinstance(a, ca.Function):
            assert b.name_in() == a.name_in() and b.name_out() == a.name_out()
            args = [rng.normal(size=a.size_in(i)) for i in range(a.n_in())]
            for ya, yb in zip(a.call(args), b.call(args)):
                assert np.array_equal(np.array(ya), np.array(yb)), (field.name, name)
        elif isinstance(a, np.ndarray):
            assert np.array_equal(a, b) and a.dtype == b.dtype
        elif field.name != "_cache":
            assert a == b, field.name
    assert first.n_links == again.n_links == 4


def test_batched_outputs_compiled_agree_with_the_vm(cache):
    """batch_function on compiled C (mapped over the samples) against the numpy
    translation of the same graph, at 200 random samples."""
    from snakeocp.batch import batch_function
    from snakeocp.models import make_model
    from snakeocp.params import paper_params

    model = make_model("complex", paper_params("complex", 4))
    rng = np.random.default_rng(5)
    k = 200
    x, u = rng.normal(size=(model.n_x, k)), rng.normal(size=(model.n_u, k))
    p = model.default_params
    compiled.set_enabled(False)
    vm = batch_function(model.outputs)(x, u, p, k=k)
    compiled.set_enabled(True)
    cc = batch_function(model.outputs)
    assert cc.f.class_name() == "External"
    for a, b in zip(vm, cc(x, u, p, k=k)):
        assert a.shape == b.shape
        assert np.allclose(a, b, rtol=1e-12, atol=1e-14)


def test_compiled_integrator_is_bit_identical_to_the_vm_and_loads_from_the_cache(cache):
    """A short run of the control-oriented model (N = 4): the first request of an
    integrator runs on the VM, the second compiles it, the third loads it; all
    give the VM's trajectory bit for bit."""
    from snakeocp.gaits import Gait, JointPD
    from snakeocp.models import make_model
    from snakeocp.params import paper_params
    from snakeocp.simulate import simulate

    gait = Gait("lateral", amplitude=0.04, frequency=2.0, phase_shift=0.7)
    t = np.linspace(0.0, 3.0, 31)

    def run():
        compiled.REPORTS.clear()
        model = make_model("control-oriented", paper_params("control-oriented", 4))
        tr = simulate(model, gait, JointPD(), solver="idas", timepts=t, rtol=1e-8, atol=1e-8)
        return tr, {r.action for r in compiled.REPORTS if r.name.endswith("_acceleration")}

    compiled.set_enabled(False)
    vm, _ = run()
    compiled.set_enabled(True)
    runs = [run() for _ in range(3)]
    assert [actions for _, actions in runs] == [{"deferred"}, {"compiled"}, {"loaded"}]
    for tr, _ in runs:
        assert np.array_equal(tr.x, vm.x) and np.array_equal(tr.t, vm.t)
    kinds = {row["kind"] for row in compiled.cache_info()["functions"]}
    assert "integrator" in kinds and all(r["valid"] for r in compiled.cache_info()["functions"])


@pytest.mark.parametrize("path", ["reduced", "adjoint"])
def test_compiled_monodromy_agrees_with_the_vm(cache, monkeypatch, path):
    """The period map runs on the compiled DAE and its monodromy comes compiled
    too: from the reduced closed loop's variational equations (the default for
    this model) or from adjoint sensitivities on the compiled DAE (its Jacobian
    from the library; what the complex model uses). Same orbit and Floquet
    moduli as the VM's forward sensitivities, to far below the shooting
    tolerance (control-oriented, N = 4)."""
    from snakeocp.analysis import find_periodic_orbit, reduced_monodromy
    from snakeocp.gaits import Gait, JointPD
    from snakeocp.models import make_model
    from snakeocp.params import paper_params

    monkeypatch.setenv("SNAKEOCP_COMPILE_EAGER", "1")
    if path == "adjoint":
        monkeypatch.setattr(reduced_monodromy, "applies", lambda model, kind: False)
    gait = Gait("lateral", amplitude=0.04, frequency=2.0, phase_shift=0.7)

    def orbit():
        compiled.REPORTS.clear()
        model = make_model("control-oriented", paper_params("control-oriented", 4))
        o = find_periodic_orbit(model, gait, JointPD(), tol=1e-9, integrator_tol=1e-10)
        reduced = any("reduced_monodromy" in r.name for r in compiled.REPORTS)
        assert reduced == (path == "reduced" and compiled.enabled())
        return o, {r.action for r in compiled.REPORTS
                   if r.name.endswith("_acceleration") or "reduced_monodromy" in r.name}

    compiled.set_enabled(False)
    vm, _ = orbit()
    compiled.set_enabled(True)
    co, actions = orbit()
    assert "compiled" in actions and actions <= {"compiled", "loaded"}
    assert vm.success and co.success
    assert np.allclose(co.reduced_state, vm.reduced_state, rtol=0, atol=1e-9)
    moduli = [np.sort([f["modulus"] for f in o.floquet]) for o in (vm, co)]
    assert np.max(np.abs(moduli[0] - moduli[1])) < 1e-9
    assert np.allclose(co.monodromy, vm.monodromy, rtol=1e-7, atol=1e-9)
    assert max(moduli[0]) > 0.1         # a nontrivial spectrum, not all zeros


def test_four_processes_build_one_integrator_library_once(cache):
    """The integrators' DAE libraries (which the period map's sensitivities use
    too) are built once when four processes ask for the same one at once; the
    other three load it and all integrate to the same state."""
    script = textwrap.dedent("""
        import json
        import casadi as ca
        from snakeocp import compiled
        x, z, p = ca.SX.sym("x", 2), ca.SX.sym("z"), ca.SX.sym("p")
        dae = {"x": x, "z": z, "p": p,
               "ode": ca.vertcat(x[1], -p * ca.sin(x[0]) - 0.1 * z),
               "alg": z - x[1] ** 3}
        F = compiled.integrator("race", "idas", dae, 0.0, [0.5, 1.0],
                                {"abstol": 1e-10, "reltol": 1e-10})
        xf = F(x0=[1.0, 0.0], z0=0.0, p=2.0)["xf"]
        print(json.dumps({"actions": [r.action for r in compiled.REPORTS],
                          "xf": [float(v) for v in ca.DM(xf).full().ravel()]}))
    """)
    env = {**os.environ, "SNAKEOCP_COMPILE_EAGER": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(4)]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        results.append(json.loads(out))
    assert sorted(a for r in results for a in r["actions"]) == [
        "compiled", "loaded", "loaded", "loaded"]
    assert all(r["xf"] == results[0]["xf"] for r in results)
    assert abs(results[0]["xf"][0] - 1.0) > 1e-3          # it did integrate
    rows = compiled.cache_info()["functions"]
    assert len(rows) == 1 and rows[0]["valid"]
    assert not list(cache.glob(".build-*"))


def test_a_big_source_is_built_quick_and_optimised_in_the_background(cache, monkeypatch):
    """Over the size limit, the first request gets an -O0 library at once and a
    detached process builds the -O1 entry, which the next request loads; both
    compute the same values. SNAKEOCP_COMPILE_BACKGROUND=0 builds -O1 at once."""
    import time

    from snakeocp.compiled import background

    monkeypatch.setattr(background, "BIG_SOURCE", 100)         # every source is big
    f = _function("f_big")
    x, p = [0.3, -1.2, 0.7, 2.0], [0.5, -0.25]
    g1 = compiled.compile_function(f)
    assert compiled.REPORTS[-1].action == "compiled"
    records = [json.loads(m.read_text()) for m in cache.glob("f_big-*.json")]
    assert [r["flags"] for r in records] == [["-O0"]]
    deadline = time.monotonic() + 120
    while len(list(cache.glob("f_big-*.json"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    records = sorted(json.loads(m.read_text())["flags"] for m in cache.glob("f_big-*.json"))
    assert records == [["-O0"], ["-O1"]]
    g2 = compiled.compile_function(f)
    assert compiled.REPORTS[-1].action == "loaded"
    assert "-O1" in json.loads(Path(compiled.REPORTS[-1].path).with_suffix(".json")
                               .read_text())["flags"]
    assert np.array_equal(np.array(g1(x, p)), np.array(g2(x, p)))
    assert np.allclose(np.array(g2(x, p)), np.array(f(x, p)), rtol=1e-12, atol=0)
    assert not list(cache.glob(".*.c")) and not list(cache.glob(".build-*"))
    monkeypatch.setenv("SNAKEOCP_COMPILE_BACKGROUND", "0")
    compiled.compile_function(_function("f_big_now"))
    assert [json.loads(m.read_text())["flags"] for m in cache.glob("f_big_now-*.json")] == [
        ["-O1"]]


def test_a_known_function_is_serialised_once_and_keeps_its_key(cache, monkeypatch):
    """compile_function(known_as=...): the digest of the serialisation (the entry's
    key) is kept under that name, so the next call does not serialise the Function;
    under a new name (a new package version) the same Function loads the same
    library; a changed Function gets its own; a damaged record is made again."""
    f = _function()
    g = compiled.compile_function(f, known_as="v1\nf")
    (record,) = cache.glob("f_test-*.serial")
    serialised = []
    plain = ca.Function.serialize
    monkeypatch.setattr(ca.Function, "serialize",
                        lambda self, *a: serialised.append(self.name()) or plain(self, *a))
    compiled.compile_function(f, known_as="v1\nf")
    assert serialised == []
    compiled.compile_function(f, known_as="v2\nf")
    compiled.compile_function(_function(scale=2.0), known_as="v3\nf")
    record.write_text("not a digest")
    compiled.compile_function(f, known_as="v1\nf")
    assert [r.action for r in compiled.REPORTS] == ["compiled", "loaded", "loaded", "compiled",
                                                   "loaded"]
    assert serialised == ["f_test"] * 3 and len(record.read_text().strip()) == 64
    x, p = np.array([0.3, -0.2, 0.5, 0.1]), np.array([0.7, -1.1])
    assert np.allclose(np.array(g(x, p)), np.array(f(x, p)), rtol=1e-12, atol=0)


def test_an_entry_damaged_after_it_was_loaded_is_checked_again(cache):
    """entry_ok skips the hash of a library it found whole in this process only while
    its files keep their size, time and inode: rewritten in place since (here with a
    time one second later), the entry is checked in full and rebuilt."""
    import os

    f = _function()
    compiled.compile_function(f)
    compiled.compile_function(f)                        # found whole: remembered
    lib = next(cache.glob("*.so"))
    data = bytearray(lib.read_bytes())
    data[len(data) // 2] ^= 0xFF
    st = lib.stat()
    lib.write_bytes(bytes(data))
    os.utime(lib, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    compiled.compile_function(f)
    assert [r.action for r in compiled.REPORTS] == ["compiled", "loaded", "compiled"]
    assert json.loads(lib.with_suffix(".json").read_text())["sha256"] == _common.sha256_file(lib)


@pytest.mark.parametrize("path", [None, "", "/nonexistent", "/usr/bin:/bin"])
def test_compiler_lookup_agrees_with_shutil_which(monkeypatch, path):
    """compiled._common._which (no shutil import at start-up) finds what shutil.which
    finds, for an unset, empty, useless and ordinary PATH."""
    import shutil

    if path is None:
        monkeypatch.delenv("PATH", raising=False)
    else:
        monkeypatch.setenv("PATH", path)
    for name in ("gcc", "cc", "sh", "/bin/sh", "no-such-compiler-xyz", "bin/sh"):
        assert _common._which(name) == shutil.which(name), name
