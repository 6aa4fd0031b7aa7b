"""The computed torque (partial feedback linearisation) solves the KKT system
[M -B; S 0] [vdot; u] = [b; ubar]: checked against numpy's dense solve of that
system, built from the model's own M, b and B, at random states and commands."""

import numpy as np
import pytest

from snakeocp.models import make_model


@pytest.mark.parametrize("name", ["complex", "control-oriented"])
def test_computed_torque_is_the_kkt_solution(name):
    model = make_model(name, None)
    rng = np.random.default_rng(5)
    p = model.default_params
    S = model.joint_selector
    nq, nu = model.n_q, model.n_u
    scale = 0.5 if name == "complex" else 0.03
    for _ in range(30):
        x = rng.normal(size=model.n_x) * scale
        ubar = rng.normal(size=nu) * 5
        M = np.array(model.mass_matrix(x, p))
        b = np.array(model.bias(x, p)).ravel()
        B = np.array(model.input_matrix(x, p))
        kkt = np.block([[M, -B], [S, np.zeros((nu, nu))]])
        ref = np.linalg.solve(kkt, np.concatenate([b, ubar]))
        vdot, u = (np.array(a).ravel() for a in model.computed_torque(x, ubar, p))
        scale_v = max(1.0, np.abs(ref[:nq]).max())
        scale_u = max(1.0, np.abs(ref[nq:]).max())
        assert np.abs(vdot - ref[:nq]).max() < 1e-10 * scale_v
        assert np.abs(u - ref[nq:]).max() < 1e-10 * scale_u
        # and the dynamics hold with the joint accelerations commanded
        r = np.array(model.residual(x, vdot, u, p)).ravel()
        assert np.abs(r).max() < 1e-10 * max(1.0, np.abs(b).max())
        assert np.allclose(S @ vdot, ubar, atol=1e-10 * np.abs(ubar).max())
