"""Smoothed Mohr-Coulomb return mapping: consistency, tangent, agreement with the classic criterion."""

import math

import numpy as np
import pytest


def _params(n, c=1e4, phi=20.0, psi=0.0, E=1e8, nu=0.3):
    from dike_fem.plasticity import PointParams

    return PointParams(np.full(n, E), nu, c, math.tan(math.radians(phi)), math.tan(math.radians(psi)))


def _paths(n, seed=0, scale=3e-4):
    rng = np.random.default_rng(seed)
    sig_n = np.zeros((n, 4))
    sig_n[:, :3] = -rng.uniform(2e4, 1e5, size=(n, 1))  # isotropic compression 20-100 kPa
    deps = rng.normal(size=(n, 4)) * scale
    return sig_n, deps


@pytest.mark.parametrize("psi", [0.0, 20.0])
def test_return_mapping_consistency_and_tangent(psi):
    from dike_fem.plasticity import ReturnMapping, yield_value

    n = 300
    prm = _params(n, psi=psi)
    sig_n, deps = _paths(n)
    rm = ReturnMapping()
    sig, Ct, plastic, dlam = rm(deps, sig_n, prm)
    assert rm.last_stats["unconverged"] == 0
    assert 30 < plastic.sum() < n   # both elastic and plastic points in the sample
    f = yield_value(sig, prm)
    scale = 1e4
    assert np.abs(f[plastic]).max() < 1e-6 * scale          # returned onto the surface
    assert f[~plastic].max() <= 1e-9 * scale                 # elastic points stay inside
    assert (dlam[plastic] > 0).all() and (dlam[~plastic] == 0).all()
    np.testing.assert_allclose(Ct[~plastic], prm.C[~plastic])
    # consistent tangent = finite-difference derivative of the return mapping
    h = 1e-9
    for i in np.nonzero(plastic)[0][:3]:
        fd = np.zeros((4, 4))
        for j in range(4):
            d = deps[i:i + 1].copy()
            d[0, j] += h
            sp = rm(d, sig_n[i:i + 1], prm.subset([i]), want_tangent=False)[0]
            d[0, j] -= 2 * h
            sm = rm(d, sig_n[i:i + 1], prm.subset([i]), want_tangent=False)[0]
            fd[:, j] = (sp - sm)[0] / (2 * h)
        assert np.abs(fd - Ct[i]).max() <= 1e-4 * np.abs(Ct[i]).max()
    # psi = 0: no plastic volume change (except beyond the apex, where the return is associated)
    if psi == 0.0:
        Cinv = np.linalg.inv(prm.C)
        deps_e = np.einsum("nij,nj->ni", Cinv, sig - sig_n)
        deps_p = deps - deps_e
        sig_tr = sig_n + np.einsum("nij,nj->ni", prm.C, deps)
        sphi, cphi = math.sin(math.radians(20)), math.cos(math.radians(20))
        a = 0.25 * 1e4 / math.tan(math.radians(20))
        cone = sig_tr[:, :3].mean(1) * sphi + a * sphi - 1e4 * cphi < -0.05 * 1e4 * cphi
        assert (cone & plastic).sum() > 20
        assert np.abs(deps_p[cone, :3].sum(1)).max() < 1e-12 + 1e-7 * np.abs(deps_p).max()


def test_smoothed_surface_matches_classic_mohr_coulomb():
    """Inside the Abbo-Sloan transition angle and away from the apex, f equals the classic MC criterion."""
    from dike_fem.plasticity import PointParams, classic_mc, yield_value

    rng = np.random.default_rng(1)
    n = 2000
    c, phi = 1e4, 30.0
    prm = PointParams(np.full(n, 1e8), 0.3, c, math.tan(math.radians(phi)), 0.0, apex_ratio=1e-4)
    p = -rng.uniform(1e4, 2e5, n)
    # principal stresses in the (x, y) plane plus s_zz, rotated by a random angle
    s1, s2, s3 = p + rng.normal(0, 5e4, n), p + rng.normal(0, 5e4, n), p + rng.normal(0, 5e4, n)
    a = rng.uniform(0, np.pi, n)
    sig = np.stack([s1 * np.cos(a) ** 2 + s2 * np.sin(a) ** 2, s1 * np.sin(a) ** 2 + s2 * np.cos(a) ** 2, s3,
                    math.sqrt(2) * (s1 - s2) * np.sin(a) * np.cos(a)], axis=1)
    ps = np.sort(np.stack([s1, s2, s3], 1), 1)
    dev = ps - ps.mean(1, keepdims=True)
    J2 = 0.5 * (dev ** 2).sum(1)
    J3 = dev.prod(1)
    theta = np.arcsin(np.clip(-3 * math.sqrt(3) * J3 / (2 * J2 ** 1.5), -1, 1)) / 3
    inner = np.abs(theta) < math.radians(25.0)
    fs = yield_value(sig, prm)
    fc = classic_mc(sig, c, phi)
    ref = np.abs(ps).max(1)
    assert inner.sum() > 500
    assert np.abs(fs - fc)[inner].max() < 1e-6 * ref[inner].max()
    # outside the transition angle the rounded edge lies within a few percent of the hexagon
    assert np.abs(fs - fc)[~inner].max() < 0.03 * ref[~inner].max()


def test_strength_reduction_of_parameters():
    prm = _params(4, c=1e4, phi=30.0, psi=10.0)
    r = prm.reduced(2.0)
    np.testing.assert_allclose(r.c, 5e3)
    np.testing.assert_allclose(r.tan_phi, math.tan(math.radians(30)) / 2)
    assert (r.tan_psi <= r.tan_phi).all()


def test_bad_material():
    from dike_fem.plasticity import MohrCoulomb
    from rev2dike.errors import InputError

    with pytest.raises(InputError, match="psi"):
        MohrCoulomb(E=1e7, nu=0.3, c=1e3, phi_deg=20, psi_deg=30).validate()
    with pytest.raises(InputError, match="nu"):
        MohrCoulomb(E=1e7, nu=0.5, c=1e3, phi_deg=20).validate()


# ---------------------------------------------------------------- closed-form derivatives vs the autograd reference

def _lode_states(p, sqrt_j2, theta, rot):
    """Mandel stresses with mean stress p, sqrt(J2) and Lode angle theta (sin 3 theta = -3 sqrt3 J3 / 2 J2^1.5),
    principal axes rotated by ``rot`` in the (x, y) plane."""
    k = 2.0 / math.sqrt(3.0) * sqrt_j2
    d1, d2, d3 = (k * np.sin(theta + 2 * np.pi / 3), k * np.sin(theta), k * np.sin(theta - 2 * np.pi / 3))
    c, s = np.cos(rot), np.sin(rot)
    return np.stack([p + d1 * c * c + d2 * s * s, p + d1 * s * s + d2 * c * c, p + d3,
                     math.sqrt(2) * (d1 - d2) * s * c], 1)


def _hard_states(c=1e4, phi=20.0, seed=5):
    """Random states plus the special ones: the edges theta = +-theta_T (1e-7 rad either side), theta -> +-30 deg
    (the clamp of the Lode sine), theta = 0, next to the smoothed apex and at the tip (J2 -> 0)."""
    from dike_fem.plasticity import THETA_T

    rng = np.random.default_rng(seed)
    sp, tp = math.sin(math.radians(phi)), math.tan(math.radians(phi))
    p_tip = c / tp - 0.25 * c / tp
    th_special = np.array([0.0, THETA_T - 1e-7, THETA_T + 1e-7, -THETA_T + 1e-7, -THETA_T - 1e-7,
                           math.radians(29.9), -math.radians(29.9), math.pi / 6, -math.pi / 6, math.radians(29.999)])
    n_r = 300
    th = np.concatenate([rng.uniform(-math.pi / 6, math.pi / 6, n_r), np.repeat(th_special, 4)])
    m = th.size
    p = np.concatenate([-rng.uniform(0, 2e5, n_r), np.tile([-5e4, -2e3, p_tip - 10.0, p_tip + 1e3], th_special.size)])
    q = np.concatenate([rng.uniform(1e2, 1e5, n_r), np.tile([3e4, 1e3, 1.0, 20.0], th_special.size)])
    sig = _lode_states(p, q, th, rng.uniform(0, np.pi, m))
    tip = np.zeros((6, 4))
    tip[:, :3] = p_tip
    tip[:, 3] = [0.0, 1e-3, -1e-2, 0.0, 0.0, 0.1]
    tip[3, 0] += 1e-3
    tip[4, 2] -= 1e-2
    return np.concatenate([sig, tip, [[0.0, 0.0, 0.0, 0.0]]]), sp


@pytest.mark.parametrize("alpha", [0.0, 20.0, 35.0])
def test_closed_form_derivatives_match_autograd(alpha):
    """h, dh/dsigma and d2h/dsigma2 (invariant chain rule) against batched autograd, incl. edges, apex, tip."""
    from dike_fem.plasticity import _invariants, h_derivatives

    sig, _ = _hard_states()
    n = sig.shape[0]
    sa, ca = math.sin(math.radians(alpha)), math.cos(math.radians(alpha))
    args = (sig, np.full(n, sa), np.full(n, ca), np.full(n, 1e4), np.full(n, 0.25 * 1e4 / math.tan(0.35) * sa + 1e2))
    ref = h_derivatives(*args, method="autograd")
    new = h_derivatives(*args, method="closed")
    inv = _invariants(sig, 0)
    # round-off of the state itself: at the tip the deviator is ~1e-6 of |sigma| (cond = |sigma| / sqrt(J2));
    # within 0.01 deg of theta = +-30 deg the *reference* loses digits (autograd goes through asin and sin(3 theta),
    # whose derivatives 1/sqrt(1 - u^2) cancel analytically): there the closed form is checked against mpmath below
    cond = np.abs(sig).max(1) / np.sqrt(inv["J2"])
    tol = 1e-10 * np.maximum(1.0, cond / 1e3)
    tol[np.abs(inv["th"]) > math.radians(29.99)] = 1e-8
    for k, (r, x) in enumerate(zip(ref, new)):
        assert np.isfinite(x).all()
        sc = np.abs(r).reshape(n, -1).max(1) + 1e-300
        err = np.abs(x - r).reshape(n, -1).max(1) / sc
        assert (err <= tol).all(), (k, err.max(), sig[np.argmax(err / tol)])
        assert np.median(err) < 1e-13


def test_closed_form_hessian_exact_near_30_degrees():
    """At theta = 29.999 deg (near triaxial compression, outer Abbo-Sloan branch) the closed-form Hessian equals a
    50-digit mpmath differentiation of h to 1e-13; the autograd reference is only good to ~1e-10 there."""
    mp = pytest.importorskip("mpmath")
    from dike_fem.plasticity import THETA_T, h_derivatives

    mp.mp.dps = 40
    sa, ca = mp.sin(mp.radians(20)), mp.cos(mp.radians(20))
    c, asn = mp.mpf(1e4), mp.mpf(1234.5)

    def h_mp(*s):
        p = (s[0] + s[1] + s[2]) / 3
        d0, d1, d2, d3 = s[0] - p, s[1] - p, s[2] - p, s[3]
        J2 = (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / 2
        u = -3 * mp.sqrt(3) * d2 * (d0 * d1 - d3 * d3 / 2) / (2 * J2 * mp.sqrt(J2))
        th = mp.asin(u) / 3
        sg = -1 if th < 0 else 1
        T = mp.mpf(THETA_T)
        ct, st, c3, s3t, s6, c6 = mp.cos(T), mp.sin(T), mp.cos(3 * T), mp.sin(3 * T), mp.sin(6 * T), mp.cos(6 * T)
        k1, k2 = ct - sa * st / mp.sqrt(3), sg * st + sa * ct / mp.sqrt(3)
        Cc = (-c3 * k1 - 3 * sg * s3t * k2) / (18 * c3 ** 3)
        Bc = (sg * s6 * k1 - 6 * c6 * k2) / (18 * c3 ** 3)
        Ac = -sa * sg * st / mp.sqrt(3) - Bc * sg * s3t - Cc * s3t * s3t + ct
        K = Ac + Bc * u + Cc * u * u if abs(th) > T else mp.cos(th) - sa * mp.sin(th) / mp.sqrt(3)
        return p * sa + mp.sqrt(J2 * K * K + asn * asn) - c * ca

    for theta in (29.999, -29.999, 10.0):
        sig = _lode_states(np.array([-5e4]), np.array([3e4]), np.array([math.radians(theta)]), np.array([0.4]))
        x0 = [mp.mpf(float(v)) for v in sig[0]]
        H = np.zeros((4, 4))
        for i in range(4):
            for j in range(i, 4):
                o = [0] * 4
                o[i] += 1
                o[j] += 1
                H[i, j] = H[j, i] = float(mp.diff(h_mp, x0, tuple(o)))
        _, _, Hc = h_derivatives(sig, float(sa), float(ca), 1e4, 1234.5)
        assert np.abs(Hc[0] - H).max() <= 1e-13 * np.abs(H).max()


def test_closed_form_hessian_is_derivative_of_gradient():
    """Independent of autograd: central differences of the closed-form gradient give its Hessian (away from the
    theta_T switch and the clamp)."""
    from dike_fem.plasticity import h_derivatives

    rng = np.random.default_rng(8)
    n = 200
    th = rng.uniform(-0.44, 0.44, n)   # |theta| < 25.2 deg and the outer band checked below
    th[: n // 2] = np.sign(th[: n // 2] + 1e-9) * rng.uniform(0.46, 0.51, n // 2)  # 26.4-29.2 deg
    sig = _lode_states(-rng.uniform(1e3, 1e5, n), rng.uniform(1e3, 5e4, n), th, rng.uniform(0, np.pi, n))
    sa = math.sin(math.radians(25.0))
    pr = (np.full(n, sa), np.full(n, math.cos(math.radians(25.0))), np.full(n, 5e3), np.full(n, 800.0))
    h0, g0, H0 = h_derivatives(sig, *pr)
    eps = 1e-3
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        hp, gp, _ = h_derivatives(sig + d, *pr)
        hm, gm, _ = h_derivatives(sig - d, *pr)
        np.testing.assert_allclose((hp - hm) / (2 * eps), g0[:, j], rtol=1e-6, atol=1e-7)   # |dh| ~ 0.1-1
        np.testing.assert_allclose((gp - gm) / (2 * eps), H0[:, :, j], rtol=1e-5,
                                   atol=1e-6 * np.abs(H0).max())


@pytest.mark.parametrize("psi", [0.0, 20.0])
def test_closed_return_mapping_matches_autograd(psi):
    """Returned stresses, dlambda, plastic sets and consistent tangents of the closed-form path equal the autograd
    reference (same local Newton) to round-off, incl. returns to the apex and tension beyond the tip, cold and
    warm started."""
    from dike_fem.plasticity import ReturnMapping

    rng = np.random.default_rng(11)
    n = 400
    prm = _params(n, psi=psi)
    sig_n, deps = _paths(n, seed=2, scale=5e-4)
    sig_n[:60, :3] = -rng.uniform(0, 3e3, size=(60, 1))       # near the apex (p_tip = 20.6 kPa tension)
    deps[:30, :3] += 5e-4                                      # pulled beyond it (tip returns, tension cut-off)
    deps[30:60, :3] += rng.uniform(0, 5e-4, size=(30, 1))
    ra, rc = ReturnMapping(derivatives="autograd"), ReturnMapping()
    warm = None
    for k in range(2):
        s0, C0, p0, l0 = ra(deps, sig_n, prm, warm=warm)
        s1, C1, p1, l1 = rc(deps, sig_n, prm, warm=warm)
        assert ra.last_stats == rc.last_stats
        assert rc.last_stats["apex"] > 30 and rc.last_stats["unconverged"] == 0
        assert rc.last_stats["tip_returns"] > 10 or k == 1     # the warm start from the tip converges
        np.testing.assert_array_equal(p0, p1)
        sc = np.abs(s0).max(1)[:, None]
        assert (np.abs(s1 - s0) / sc).max() < 1e-10
        np.testing.assert_allclose(l1, l0, rtol=1e-9, atol=1e-18)
        cs = np.abs(C0).reshape(n, -1).max(1)[:, None, None]
        assert (np.abs(C1 - C0) / cs).max() < 1e-9
        warm = (0.5 * (s0 + sig_n), l0 * 0.7)     # a warm start that is not the solution
    # want_tangent=False gives the same stresses
    s2, C2, _, _ = rc(deps, sig_n, prm, want_tangent=False)
    assert C2 is None
    np.testing.assert_array_equal(s2, rc(deps, sig_n, prm)[0])


def test_bad_derivatives_flag():
    from dike_fem.plasticity import ReturnMapping
    from rev2dike.errors import InputError

    with pytest.raises(InputError, match="derivatives"):
        ReturnMapping(derivatives="numba")
