"""Richards solver against Tracy's analytical infiltration (1D Gardner soil): the reference itself, then the solver."""

import math

import numpy as np
import pytest

from dike_fem.seepage_cases import TRACY, tracy_1d, tracy_column, tracy_errors


def test_tracy_reference_satisfies_its_pde_and_boundaries():
    p = dict(TRACY)
    a, d_theta = p["alpha"], p["theta_s"] - p["theta_r"]
    D = p["k_sat"] / (a * d_theta)
    z = np.linspace(0.1, 0.9, 9)
    t, dz, dt = 5000.0, 1e-4, 1.0
    u = lambda zz, tt: np.exp(a * tracy_1d(zz, tt, **p)[0])  # noqa: E731
    u_t = (u(z, t + dt) - u(z, t - dt)) / (2 * dt)
    u_z = (u(z + dz, t) - u(z - dz, t)) / (2 * dz)
    u_zz = (u(z + dz, t) - 2 * u(z, t) + u(z - dz, t)) / dz ** 2
    resid = u_t - D * u_zz - a * D * u_z
    assert np.max(np.abs(resid)) < 1e-4 * np.max(np.abs(u_t))
    h_end, _ = tracy_1d(np.array([0.0, p["L"]]), t, **p)
    assert h_end[0] == pytest.approx(p["h_r"], abs=1e-9) and h_end[1] == pytest.approx(p["h_top"], abs=1e-9)
    # late time: the steady profile u_r + w0 (1 - e^{-a z}) / (1 - e^{-a L})
    zz = np.linspace(0, 1, 11)
    u_r = math.exp(a * p["h_r"])
    steady = u_r + (1 - u_r) * (1 - np.exp(-a * zz)) / (1 - math.exp(-a * p["L"]))
    np.testing.assert_allclose(np.exp(a * tracy_1d(zz, 1e7, **p)[0]), steady, rtol=1e-10)


@pytest.mark.parametrize("lumped", [True, False], ids=["lumped", "consistent"])
def test_solver_matches_tracy_and_conserves_mass(lumped):
    solver, p = tracy_column(50, dt_max=80.0, options=dict(mass_lumping=lumped))
    solver.run(2.0e4)
    err = tracy_errors(solver, p)
    # N = 50, default conductivity "loglinear": theta L2 error 2.5e-3 of (theta_s - theta_r) in both variants
    # ("gauss": 4.0e-3); infiltrated volume -1.6 % lumped, -0.32 % consistent ("gauss": -1.2 %, +0.11 %), first
    # order with dt ~ dz (docs/seepage.md, "Conductivity")
    assert err["theta_l2"] < 6e-3
    assert abs(solver.mass_balance_error()) < 1e-9
    assert abs(err["dv_num"] / err["dv_exact"] - 1) < (2e-2 if lumped else 4e-3)
    # the boundary reaction at the top is the infiltration: it matches the change of storage
    assert solver.cumulative_inflow["fixed head"] == pytest.approx(err["dv_num"], rel=1e-8)
    # the time stepper grew dt from 1 s to its cap and did not stall
    assert max(r.dt for r in solver.history) == pytest.approx(80.0)
    assert len(solver.history) < 600


def test_picard_and_newton_solve_the_same_discrete_equations():
    # same start (the analytic profile at 2000 s) and the same fixed steps: both linearisations must converge
    # to the same discrete solution, Newton in fewer iterations than Celia's modified Picard
    from dike_fem.seepage import RichardsSolver

    opts = dict(dt_initial=20.0, dt_max=20.0, dt_min=10.0, grow=1.0, picard_fallback=False, newton_tol=1e-9)
    out = {}
    for lin in ("newton", "picard"):
        s, p = tracy_column(40, linearization=lin, options=opts)
        s2 = RichardsSolver(s.mesh, s.materials, facet_tags=s.facet_tags, boundaries=s.bnd,
                            initial=lambda x: tracy_1d(x[0], 2000.0, **p)[0], options=s.opt)
        s2.run(1000.0)
        out[lin] = s2
    s_n, s_p = out["newton"], out["picard"]
    assert len(s_n.history) == len(s_p.history) == 50
    np.testing.assert_allclose(s_n.h.x.array, s_p.h.x.array, atol=1e-6)
    assert sum(r.newton_its for r in s_p.history) > 1.3 * sum(r.newton_its for r in s_n.history)
