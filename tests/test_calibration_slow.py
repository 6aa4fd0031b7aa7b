"""The full calibration on the default gait set (slow: minutes)."""

import pytest

from snakeocp.calibration import fit, gait_set, generate_data
from snakeocp.calibration.data import PAPER_AMPLITUDE_MAP
from snakeocp.calibration.report import amplitude_scaling, evaluate
from snakeocp.params import ControlOrientedParams

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def data():
    return generate_data(gait_set("default"))


def test_poor_start_reaches_the_same_optimum_on_complex_data(data):
    ref = fit(data)
    start = {k: 3 * v for k, v in ControlOrientedParams.paper().coefficients().items()}
    poor = fit(data, start=start)
    assert ref.success and poor.success
    assert poor.cost == pytest.approx(ref.cost, rel=1e-6)
    for k in ref.coefficients:
        assert poor.coefficients[k] == pytest.approx(ref.coefficients[k], rel=1e-3)


def test_velocity_amplitude_law_and_the_power_map(data):
    """Eq. (40g) propels quadratically in the joint motion, the complex model does
    not; a power-law map alpha_co ~ alpha^gamma fitted per pattern finds gamma close
    to half the complex model's slope."""
    errs = evaluate(data, data.runs, ControlOrientedParams.paper().coefficients(),
                    PAPER_AMPLITUDE_MAP)
    rows = {r["pattern"]: r for r in amplitude_scaling(errs["gaits"], data)}
    for pat in ("lateral", "eel"):
        assert rows[pat]["slope_model"] == pytest.approx(2.0, abs=0.05)
        assert rows[pat]["slope_reference"] < 1.8
    res = fit(data, amplitude_map="per-pattern", amplitude_power=True)
    assert res.success
    for pat in ("lateral", "eel"):
        assert res.amplitude_exponent[pat] == pytest.approx(
            rows[pat]["slope_reference"] / 2, abs=0.1)
