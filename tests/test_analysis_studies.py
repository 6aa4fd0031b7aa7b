"""The Section III studies run and write their figures (thin scripts over the package)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.mark.parametrize("script,png", [
    ("fig1_propulsive_force_maps.py", "fig1_propulsive_force_maps.png"),
    pytest.param("fig3_link_displacement.py", "fig3_link_displacement.png",
                 marks=pytest.mark.slow),         # fig1 is the fast representative
])
def test_study_writes_png(tmp_path, script, png):
    r = subprocess.run([sys.executable, str(STUDIES / script), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / png).stat().st_size > 10_000
    json.loads(r.stdout)


@pytest.mark.slow
def test_fig2_study(tmp_path):
    r = subprocess.run([sys.executable, str(STUDIES / "fig2_turning.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["proposition_1_lateral"]["holds"] and out["proposition_1_eel"]["holds"]
    assert (tmp_path / "fig2_turning_rates.png").exists()
