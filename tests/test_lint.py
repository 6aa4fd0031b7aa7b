"""The codebase passes ruff with the configuration in pyproject.toml (pyflakes:
unused imports and variables, undefined names; pycodestyle: line length 100), and
mypy on the typed core that pyproject.toml's ``[tool.mypy] files`` names."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff():
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    return exe if Path(exe).exists() else None


@pytest.mark.skipif(_ruff() is None, reason="ruff is not installed (pip install -e '.[dev]')")
def test_ruff_is_clean():
    res = subprocess.run([_ruff(), "check", "snakeocp", "tests", "benchmarks", "studies"],
                         cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-1000:]


def _has_mypy() -> bool:
    import importlib.util
    return importlib.util.find_spec("mypy") is not None


@pytest.mark.skipif(not _has_mypy(), reason="mypy is not installed (pip install -e '.[dev]')")
def test_mypy_is_clean_on_the_core(tmp_path):
    """A fresh cache each time (the time CI takes: about 10-30 s on 2 cores)."""
    res = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-1000:]
    assert "Success: no issues found" in res.stdout


def test_the_mypy_core_covers_the_foundation_and_models():
    import tomllib

    files = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]["files"])
    for module in ("params", "trajectory", "status", "validity", "gaits", "nlp", "simulate"):
        assert f"snakeocp/{module}.py" in files, module
    assert {"snakeocp/models", "snakeocp/closedloop"} <= files


def test_the_package_is_marked_typed():
    assert (ROOT / "snakeocp" / "py.typed").is_file()
