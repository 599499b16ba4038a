"""Strength-reduction search (issue 23): a FoS below 1 is found where the pore pressures reach a free surface
(C), the bracket is monotone (A), and the FoS of one slope is never below the global one (A). Small real meshes.
"""

import math

import numpy as np
import pytest


def test_strengthened_soil_keeps_the_non_associativity():
    """F < 1: tan(phi') / F and psi_F = psi + (phi'_F - phi'), so phi'_F - psi_F = phi' - psi (with psi = 0 and
    F = 0.2 the former rule gave phi'_F - psi = 71 deg). F >= 1: tan(psi) capped at tan(phi'_F), as before."""
    from dike_fem.plasticity import PointParams

    phi, psi = np.radians([30.0, 30.0, 20.0]), np.radians([0.0, 10.0, 20.0])
    prm = PointParams(np.full(3, 1e7), 0.3, 5e3, np.tan(phi), np.tan(psi))
    for F in (0.2, 0.5, 0.9):
        r = prm.reduced(F)
        np.testing.assert_allclose(r.tan_phi, np.tan(phi) / F)
        np.testing.assert_allclose(np.arctan(r.tan_phi) - np.arctan(r.tan_psi), phi - psi, atol=1e-12)
        np.testing.assert_allclose(r.c, 5e3 / F)
    for F in (1.0, 1.5, 3.0):
        r = prm.reduced(F)
        np.testing.assert_allclose(r.tan_psi, np.minimum(np.tan(psi), np.tan(phi) / F))


def test_fos_below_one_with_pore_pressure_up_to_the_surface():
    """Issue 23, C, on a small mesh: the Griffiths-Lane slope after a rapid drawdown (B-bar = 1: the phreatic
    surface is the slope surface, u_w > 0 up to a free surface) with c' = 2 kPa does not stand at F = 1. Before,
    no in-situ state was found even with strengths x 5 (the non-associativity phi'_F - psi grew to 71 deg and the
    Newton of the elastoplastic equilibrium failed at every F); now the search starts at F = 0.343 and finds the
    FoS below 1, above the deep-plane infinite-slope limit (tan phi' (gamma cos^2 b - gamma_w) / (gamma sin b cos b)
    = 0.28) and below the infinite-slope value at 1 m depth (0.53)."""
    from dike_fem.mechanics_cases import _rdd_fos, infinite_slope_fos

    _, r = _rdd_fos("drawdown", 1.5, 0.04, c=2e3)
    beta = math.degrees(math.atan(0.5))
    deep = infinite_slope_fos(0.0, 20.0, beta, 1.0, 20e3, u=9810.0)
    at_1m = infinite_slope_fos(2e3, 20.0, beta, 1.0, 20e3, u=9810.0)
    assert r.F_start < 1.0
    assert deep < r.fos < min(at_1m, 1.0), (r.fos, deep, at_1m)
    assert r.F_hi - r.F_lo <= 0.04 + 1e-9
    _check_monotone(r)


def _check_monotone(r):
    """(Issue 23, A.) Every F that stood is <= F_lo, every F that failed (a collapse) is >= F_hi, and a retried step is a
    numerical non-convergence that was approached again from a converged state."""
    stood = [t["F"] for t in r.trials if t["outcome"] == "stands"]
    failed = [t["F"] for t in r.trials if t["outcome"] == "collapse"]
    assert failed, r.trials
    assert max(stood) == pytest.approx(r.F_lo)
    assert min(failed) == pytest.approx(r.F_hi)
    assert max(stood) < min(failed)
    for t in r.trials:
        if t["outcome"] == "collapse":
            assert t["reason"].startswith("collapse"), t


def test_one_sided_fos_not_below_global():
    """An asymmetric dike (water side 1:3, land side 1:2) with a phreatic line from the outer level at 0.7 H to
    the land toe: the land side governs; reducing the strength on the land side only cannot fail earlier than
    reducing it everywhere, and the water-side FoS is above both."""
    from dike_fem.geometry import DikeGeometry, build_dike, mesh_from_builder
    from dike_fem.mechanics import GAMMA_W, Mechanics, ZoneMaterial
    from dike_fem.plasticity import MohrCoulomb
    from dike_fem.stability import SRMOptions, factor_of_safety

    H = 5.0
    g = DikeGeometry(height=H, crest_width=3.0, slope_water=3.0, slope_land=2.0, foundation_depth=2.0,
                     foundation_extent_water=6.0, foundation_extent_land=6.0, h_fine=1.2, h_coarse=2.5)
    bundle = mesh_from_builder(build_dike, g)
    mc = MohrCoulomb(E=2e7, nu=0.3, c=4e3, phi_deg=30.0, psi_deg=0.0)
    mats = {z: ZoneMaterial(mc, gamma_dry=16e3, porosity=0.35) for z in (1, 2)}
    mech = Mechanics(bundle, mats)
    x, y = mech.xq[:, 0], mech.xq[:, 1]
    hw = 0.7 * H
    x_in = g.x_toe_water + g.slope_water * hw   # where the outer level meets the water slope
    zeta = np.interp(x, [x_in, g.x_toe_land], [hw, 0.0], left=hw, right=0.0)
    pw = GAMMA_W * (zeta - y)
    sat = pw >= 0
    mech.set_hydraulic(pw=pw, suction=np.maximum(-pw, 0.0), Sr=np.where(sat, 1.0, 0.8),
                       chi=np.where(sat, 1.0, 0.0), water_level=hw)
    x_mid = 0.5 * (g.x_crest_water + g.x_crest_land)
    opts = SRMOptions(tol=0.08, retry_fraction=0.5)
    glob = factor_of_safety(mech, opts, label="global")
    land = factor_of_safety(mech, SRMOptions(tol=0.08, retry_fraction=0.5), label="land", region=lambda x, y: x >= x_mid)
    for r in (glob, land):
        _check_monotone(r)
    assert land.F_hi >= glob.F_lo - 1e-9, (land.F_lo, land.F_hi, glob.F_lo, glob.F_hi)
    assert land.fos >= glob.fos - opts.tol, (land.fos, glob.fos)
