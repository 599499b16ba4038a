"""Bridge measures (rev_sim.lbm.bridge) on synthetic fields, and one small LBM doublet end to end."""

import math

import numpy as np
import pytest

from rev_sim import theory as T
from rev_sim.lbm.bridge import bridge_measures, extract_profile, liquid_clusters

W = 4.0


def _yl_field(R=20.0, D=4.0, vs=0.1, theta_deg=25.0):
    """phi of a Young-Laplace bridge (tanh profile across the meridian) between two voxel spheres."""
    b = T.solve_bridge(R, D, vs * R ** 3, math.radians(theta_deg), 1.0)
    x, y = b.profile(400)
    n = (100, 50, 50)
    idx = np.indices(n).astype(float)
    xx = idx[0] - 50.0
    rr = np.hypot(idx[1] - 25, idx[2] - 25)
    yp = np.interp(xx, x, y, left=-1.0, right=-1.0)
    phi = (0.5 + 0.5 * np.tanh(2 * (yp - rr) / W)) * (np.abs(xx) <= x.max())
    ca, cb = np.array([50.0 - R - D / 2, 25, 25]), np.array([50.0 + R + D / 2, 25, 25])
    solid = np.full(n, -1, np.int32)
    for g, c in enumerate((ca, cb)):
        solid[((idx - c[:, None, None, None]) ** 2).sum(0) <= R * R] = g
    return phi.astype(np.float32), solid, ca, cb, R, b


def test_measures_of_a_young_laplace_field():
    phi, solid, ca, cb, R, b = _yl_field()
    m = bridge_measures(phi, solid, ca, cb, R, W=W, wall_margin=1.0)
    assert m.neck == pytest.approx(b.neck, rel=0.01)
    assert m.neck_sampled == pytest.approx(b.neck, rel=0.01)
    assert math.degrees(m.delta) == pytest.approx(math.degrees(b.delta), abs=1.0)
    assert math.degrees(m.theta) == pytest.approx(25.0, abs=4.0)
    assert m.H_fit == pytest.approx(b.H, rel=0.2)
    assert m.fit_rms < 0.05 and m.asymmetry < 0.05
    prof = extract_profile(phi, solid, ca, cb, R)
    assert np.nanmin(prof.y) == pytest.approx(b.neck, rel=0.01)
    assert prof.half_distance == pytest.approx(R + 2.0)


def test_sharp_volume_and_bridge_through_neck():
    """Issue #19: the volume of the phi > 1/2 body of a Young-Laplace field is the bridge's volume, and the
    Young-Laplace bridge through its neck with its H gives back its contact angle, gap and volume."""
    from rev_sim.lbm.bridge import bridge_through_neck, sharp_volume

    phi, solid, ca, cb, R, b = _yl_field()
    # the field without its cut at the contact lines: the meridian continued at the contact radius (beyond the
    # contact line, and up to the centres, that is inside the spheres), so that the interpolation near the contact line sees no step
    x, y = b.profile(400)
    idx = np.indices(phi.shape).astype(float)
    yp = np.interp(idx[0] - 50.0, x, y)
    phi = (0.5 + 0.5 * np.tanh(2 * (yp - np.hypot(idx[1] - 25, idx[2] - 25)) / W)) * (np.abs(idx[0] - 50.0) <= R + 2)
    phi = phi.astype(np.float32)
    body = (phi > 0.5) & (solid < 0)
    assert sharp_volume(phi, solid, body, [ca, cb], [R, R]) == pytest.approx(b.V, rel=0.01)
    t = bridge_through_neck(b.neck, b.H, R, 0.5 * (cb[0] - ca[0]))
    assert math.degrees(t["theta"]) == pytest.approx(25.0, abs=1e-3)
    assert t["D"] == pytest.approx(4.0, rel=1e-5)
    assert t["V"] == pytest.approx(b.V, rel=1e-5)
    assert t["F"] == pytest.approx(b.force, rel=1e-5)
    assert math.isnan(bridge_through_neck(b.neck, math.nan, R, 0.5 * (cb[0] - ca[0]))["theta"])


def test_liquid_clusters_count_and_volume():
    from rev_sim.lbm import init as I

    n = (40, 30, 30)
    solid = np.full(n, -1, np.int32)
    a = I.droplet(n, [10, 15, 15], 5.0, W)
    two = I.droplet(n, [30, 15, 15], 5.0, W, phi=a)
    c = liquid_clusters(two, solid, W)
    assert c.n == 2
    assert c.volumes == pytest.approx([a.sum()] * 2, rel=5e-3)
    assert c.outside < 5e-3 * a.sum()
    speck = I.droplet(n, [30, 15, 15], 2.0, W, phi=a)  # a small drop (~14 % of the water with its halo)
    assert liquid_clusters(speck, solid, W, min_fraction=0.05).n == 2
    cs = liquid_clusters(speck, solid, W, min_fraction=0.2)
    assert cs.n == 1 and cs.n_fragments == 1
    assert cs.outside == pytest.approx(float(speck.sum(dtype=np.float64)) - cs.volumes[0], rel=1e-9)
    wrapped = I.droplet(n, [0.5, 15, 15], 5.0, W)  # straddles the periodic face x = 0
    assert liquid_clusters(wrapped, solid, W).n == 1
    assert liquid_clusters(wrapped, solid, W, periodic=False).n == 2


def test_lbm_doublet_end_to_end():
    """A small LBM doublet (R = 10 lu, 1000 steps): one bridge forms, it attracts the grains with equal and opposite
    forces, water is conserved, and the force is of the Young-Laplace magnitude. At R = 10 lu with W = 4 the bridge
    is far from resolved (the force is 35-40 % below Young-Laplace here, 12-14 % at R = 16 lu, see
    docs/capillary.md), so only the magnitude is checked."""
    from rev_sim.lbm.capillary_cases import doublet_run

    cfg = dict(W=4.0, gamma=0.02, rho_l=1.0, rho_g=0.1, nu_l=0.2, nu_g=0.2, M=0.1, max_steps=1000, min_steps=1000,
               check_every=250, tol=1e-3)
    R = 10.0
    V = 0.156 * R ** 3
    r = doublet_run(R, 2.5, V, 20.0, cfg)
    assert r["n_clusters"] == 1
    assert r["V"] == pytest.approx(V, rel=1e-4)
    assert 0.9 * V < r["V_bridge"] < V
    assert r["F_delta_L0"] > 0 and r["Fp_delta"] > 0  # attraction; suction in the bridge at this small gap
    assert r["Fb_delta_L0"] == pytest.approx(r["F_delta_L0"], rel=0.02)
    assert 0.5 * r["F_yl"] < r["F_delta_L0"] < 1.05 * r["F_yl"]
    # issue #19: the phi > 1/2 body holds less than the bridge's water (diffuse-interface excess at the contact
    # lines); the Young-Laplace bridge of that volume is the doublet case's reference
    assert 0.3 * r["V_bridge"] < r["V_sharp"] < r["V_bridge"]
    assert 0.5 * r["F_yl_sharp"] < r["F_delta_L0"] < 1.3 * r["F_yl_sharp"]
    assert r["F_stress_L0"] == pytest.approx(r["F_delta_L0"], rel=0.1)
