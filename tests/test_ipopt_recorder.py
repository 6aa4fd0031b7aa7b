"""The IPOPT iteration recorder keeps the best iterate, not just the last."""

import casadi as ca
import numpy as np

from snakeocp._ipopt import IterateRecorder


def _solve(lbg, ubg, max_iter=100):
    x = ca.MX.sym("x", 2)
    g = ca.vertcat(x[0] + x[1], x[0] * x[1])
    rec = IterateRecorder(2, 2, 1e-8, lbg, ubg)
    s = ca.nlpsol("s", "ipopt", {"x": x, "f": (x[0] - 2) ** 2 + (x[1] - 1) ** 2, "g": g},
                  {"iteration_callback": rec, "print_time": False, "error_on_fail": False,
                   "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter}})
    res = s(x0=[0.1, 0.2], lbg=lbg, ubg=ubg)
    return s, rec, np.array(res["x"]).ravel()


def test_feasible_problem_best_is_the_solution():
    s, rec, x = _solve([1.0, -np.inf], [1.0, 0.1])
    assert s.stats()["success"]
    assert rec.count == s.stats()["iter_count"] + 1
    assert rec.best is not None
    assert np.allclose(rec.best[1], x, atol=1e-6)


def test_infeasible_problem_keeps_the_least_violation():
    # x0 + x1 = 10 caps x0 x1 at 25: x0 x1 >= 50 cannot hold
    s, rec, x = _solve([10.0, 50.0], [10.0, np.inf], max_iter=30)
    assert not s.stats()["success"]
    assert rec.best is None
    viol, f, xl = rec.least_violation
    g = np.array([xl[0] + xl[1], xl[0] * xl[1]])
    assert viol == rec.violation(xl, g) > 0
    g_last = np.array([x[0] + x[1], x[0] * x[1]])
    assert viol <= rec.violation(x, g_last) + 1e-12


def test_bound_violation_counts_nan_as_infeasible():
    from snakeocp._ipopt import bound_violation
    assert bound_violation([0.5, 1.5], 0.0, 1.0) == 0.5
    assert bound_violation([0.5], 0.0, 1.0) == 0.0
    assert bound_violation([], 0.0, 1.0) == 0.0
    assert bound_violation([0.5, np.nan], 0.0, 1.0) == np.inf
