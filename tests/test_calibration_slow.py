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
    # every fitted coefficient three times the paper's; lambda_3 is not fitted (eq. 40f
    # only sees lambda_1/(1+lambda_3), lambda_2/(1+lambda_3)), so its start value is
    # the value it is held at and stays the paper's
    paper = ControlOrientedParams.paper().coefficients()
    start = {k: (3 * v if k in ref.free else v) for k, v in paper.items()}
    poor = fit(data, start=start)
    assert ref.success and poor.success
    assert poor.cost == pytest.approx(ref.cost, rel=1e-6)
    for k in ref.coefficients:
        assert poor.coefficients[k] == pytest.approx(ref.coefficients[k], rel=1e-3)


def test_lambda_3_only_rescales_lambda_1_and_lambda_2(data):
    """Held at another value, lambda_3 moves the fit only along the null direction."""
    ref = fit(data)
    other = fit(data, fixed={"lambda_3": 0.03})
    assert other.cost == pytest.approx(ref.cost, rel=1e-6)
    for k in ("lambda_1", "lambda_2"):
        assert other.coefficients[k] / 1.03 == pytest.approx(ref.coefficients[k] / 1.01,
                                                              rel=1e-4)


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
