"""Every notebook in ``notebooks/`` runs top to bottom, on fast settings, headless.

A small runner executes the code cells in order in one namespace, in a fresh
Python process with the Agg backend and ``SNAKEOCP_FAST=1`` (the notebooks read
it to shorten horizons and iteration counts), in a temporary folder. This needs
no Jupyter kernel; notebooks must therefore be plain Python (no ``%`` magics).
A notebook whose metadata has ``"snakeocp": {"slow": true}`` runs only with
``--runslow``; one whose ``"requires"`` lists a module that is not installed
(a part of the package still being built) is skipped with that reason. The stored notebooks must carry no outputs.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))

RUNNER = r"""
import json, sys, traceback
nb = json.load(open(sys.argv[1]))
ns = {"__name__": "__main__"}
for i, cell in enumerate(nb["cells"]):
    if cell["cell_type"] != "code":
        continue
    src = "".join(cell["source"])
    try:
        exec(compile(src, f"<{sys.argv[1]} cell {i}>", "exec"), ns)
    except Exception:
        print(f"--- cell {i} failed:\n{src}\n---", file=sys.stderr)
        traceback.print_exc()
        sys.exit(1)
    import matplotlib.pyplot as plt
    plt.close("all")
print("ok", file=sys.stderr)
"""


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _params():
    out = []
    for path in NOTEBOOKS:
        meta = json.loads(path.read_text()).get("metadata", {}).get("snakeocp", {})
        marks = [pytest.mark.slow] if meta.get("slow") else []
        missing = [m for m in meta.get("requires", []) if not _importable(m)]
        if missing:
            marks.append(pytest.mark.skip(reason=f"needs {', '.join(missing)}"))
        out.append(pytest.param(path, id=path.stem, marks=marks))
    return out


def test_there_are_notebooks():
    assert {p.stem for p in NOTEBOOKS} >= {"quickstart"}


@pytest.mark.parametrize("path", _params())
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text())
    assert nb["nbformat"] == 4
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"cell {i} has outputs"
            assert cell.get("execution_count") is None, f"cell {i} has an execution count"
            assert not any(line.lstrip().startswith(("%", "!")) for line in cell["source"]), \
                f"cell {i} uses IPython syntax"


@pytest.mark.parametrize("path", _params())
def test_notebook_runs_top_to_bottom(path, tmp_path):
    env = dict(os.environ, SNAKEOCP_FAST="1", MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(path)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-6000:]
