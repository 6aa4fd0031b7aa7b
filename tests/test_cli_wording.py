"""Refusals name the option typed (``--links``), not the API's parameter (``n_links``),
while the API keeps its own words for its callers (snakeocp.cli._wording)."""

from __future__ import annotations

import argparse

import pytest

from snakeocp.cli import main
from snakeocp.cli._wording import in_option_words

CO = ["--model", "control-oriented"]


@pytest.mark.parametrize("argv, opening", [
    (["simulate", *CO, "--links", "1"], "--links must be in [2, 100]"),
    (["simulate", *CO, "--atol", "2"], "--atol must be in"),
    (["simulate", *CO, "--omega", "-1"], "--omega (frequency) must be > 0"),
    (["simulate", *CO, "--t-final", "1", "--dt", "2"], "--dt must be in (0, --t-final] = (0, 1]"),
    (["sweep", *CO, "--grid", "omega_deg=60", "--workers", "0", "--out", "{d}/s.jsonl"],
     "--workers must be an integer >= 1"),
    (["follow-path", *CO, "--natural-frequency", "0"],
     "--natural-frequency and --damping must be > 0"),
    (["mpc", "--tol", "2"], "--tol must be in (0, 1)"),
    (["optimise-gait", *CO, "--pattern", "lateral", "--objective", "speed", "--max-iter",
      "-1"], "--max-iter must be an integer"),
])
def test_a_refusal_names_the_option_typed(argv, opening, tmp_path, capsys):
    assert main([a.format(d=tmp_path) for a in argv]) == 2
    err = [e for e in capsys.readouterr().err.splitlines() if ": error: " in e]
    assert len(err) == 1 and err[0].split(": error: ", 1)[1].startswith(opening), err


def test_the_api_keeps_its_own_words():
    from snakeocp.params import paper_params

    with pytest.raises(ValueError, match=r"^n_links must be in \[2, 100\]"):
        paper_params("control-oriented", 1)


def _parser():
    p = argparse.ArgumentParser()
    p.add_argument("--links", type=int)
    p.add_argument("--omega-deg", type=float)
    p.add_argument("--damping", type=float)
    p.add_argument("--natural-frequency", type=float)
    return p


def test_a_value_from_elsewhere_is_not_blamed_on_an_option():
    """Only an option that was given is named: N from a coefficient file, or an API
    name that is no option of the command, keeps the API's words."""
    p = _parser()
    untyped = argparse.Namespace(given_options=set())
    assert in_option_words("n_links must be in [2, 100], got 1", p, untyped) == \
        "n_links must be in [2, 100], got 1"
    typed = argparse.Namespace(given_options={"links", "natural_frequency"})
    assert in_option_words("n_links must be in [2, 100], got 1", p, typed) == \
        "--links must be in [2, 100], got 1"
    assert in_option_words("substeps must be >= 1", p, typed) == "substeps must be >= 1"
    assert in_option_words("n_links and the file differ", p, typed) == \
        "n_links and the file differ"                         # no 'must': not a refusal
    assert in_option_words("natural_frequency and damping must be > 0", p, typed) == \
        "--natural-frequency and --damping must be > 0"
    # typed in degrees: the API's range and value are in radians, so its words stay
    # and the message says which option the value came from
    deg = argparse.Namespace(given_options={"omega_deg"}, omega_deg=-5.0)
    assert in_option_words("frequency (omega) must be > 0 rad/s, got -0.0873", p, deg) == \
        "frequency (omega) must be > 0 rad/s, got -0.0873 (from --omega-deg -5)"
