"""The fused fast path (``Surrogate.fast = True``, surrogate.model.Fused) against the reference path
(``fast = False``: the readable closed-form functions of surrogate.model) and against autograd / finite differences:
values and derivatives to round-off on random weights and random histories (both hysteresis branches, scanning
curves with and without targets), at the envelope edges (S_r outside a curve's range: the inverse clipped to its
bracket), with several soils in one batch, and the state cache (reused, refreshed when the state changes).
Timings are never asserted here (``rev2dike bench surrogate-speed`` measures them)."""

import numpy as np
import pytest
import torch

from surrogate import api as A
from surrogate import model as M
from surrogate.baselines import VanGenuchten
from tests.test_surrogate_physics import random_model

KEYS = ("suction", "dsuction_dSr", "suction_std", "p_cap", "dp_cap_dSr", "p_cap_std", "chi", "dchi_dSr", "chi_std")


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _states(m, n, seed, soils=False):
    rng = np.random.default_rng(seed)
    if soils:  # several soils in one batch (the per-soil constants gathered per point)
        por = rng.choice([0.39, 0.41, 0.44], n)
        st = m.initial_state(n, "drying", por, rng.choice([20.0, 25.0], n), rng.choice([35.0, 40.0], n))
    else:
        d = rng.choice([-1, 1], n).astype(np.int8)            # both main branches to start from
        st = m.state_from_directions(d, 0.41, 22.0, 38.0)
    for _ in range(4):
        st = m.update(rng.uniform(20.0, 9000.0, n), st)
    return st


def _both(m, fn):
    m.fast = True
    f = fn()
    m.fast = False
    try:
        r = fn()
    finally:
        m.fast = True
    return f, r


def _close(g, r, rel, key=""):
    g, r = np.asarray(g, float), np.asarray(r, float)
    scale = max(float(np.max(np.abs(r))), 1e-300)
    err = float(np.max(np.abs(g - r))) if g.size else 0.0
    assert err <= rel * scale, (key, err, scale)


@pytest.mark.parametrize("seed,soils", [(0, False), (1, False), (2, True), (3, False)])
def test_fused_equals_reference(seed, soils, monkeypatch):
    monkeypatch.setattr(A, "CHUNK", 600)       # several chunks, one partial
    monkeypatch.setattr(A.Surrogate, "HEAD_CHUNK", 128)
    m = random_model(seed=seed, members=3)
    n = 1500
    st = _states(m, n, seed, soils)
    hist = st.members[0]
    assert np.any(hist["has_tgt"].numpy()) and np.any(st.direction > 0) and np.any(st.direction < 0)
    rng = np.random.default_rng(seed + 11)
    s = np.concatenate([[0.0, 1e-3, 5e5], rng.uniform(0.0, 30000.0, n - 3)])
    Sr = np.concatenate([[0.0, 1.0, 1e-9], rng.uniform(0.0, 1.0, n - 3)])   # envelope edges: clipped inverses
    (Sf, dSf), (Sr_, dSr_) = _both(m, lambda: m.Sr_and_dSr_ds(s, st))
    _close(Sf, Sr_, 1e-13, "Sr"); _close(dSf, dSr_, 1e-12, "dSr_ds")
    (_, _, sdf), (_, _, sdr) = _both(m, lambda: m.Sr_star(s * m.x_scale, st))
    _close(sdf, sdr, 1e-12, "Sr_std")
    ef, er = _both(m, lambda: m.evaluate(Sr, None, st))
    for k in KEYS:
        _close(ef[k], er[k], 1e-9, k)
    assert np.array_equal(ef["ood"], er["ood"])
    # the separate public calls go through the same fused path
    _close(m.suction(Sr, None, st), ef["suction"], 1e-14, "suction()")
    _close(m.chi(Sr, None, st), ef["chi"], 1e-14, "chi()")


def test_fused_derivatives_vs_finite_differences_and_autograd():
    m = random_model(seed=5, members=3)
    n = 800
    st = _states(m, n, 5)
    rng = np.random.default_rng(3)
    s = rng.uniform(50.0, 20000.0, n)
    S, dS = m.Sr_and_dSr_ds(s, st)
    # autograd through the reference functions, per member
    c = m._cond(st)
    x = torch.as_tensor(s * m.x_scale, dtype=M.DTYPE).requires_grad_(True)
    Sref = torch.stack([M.total(M.families(M.ell(x), mem.params(c), sm), mem.params(c))
                        for mem, sm in zip(m.members, st.members)]).mean(0)
    g = torch.autograd.grad(Sref.sum(), x)[0].numpy() * m.x_scale
    _close(S, Sref.detach().numpy(), 1e-13, "S vs autograd ref")
    _close(dS, g, 1e-11, "dS vs autograd")
    # central differences of the fast path itself, away from kinks (points where the one-sided slopes agree)
    h = 1e-4 * s
    Sp, _ = m.Sr_and_dSr_ds(s + h, st)
    Sm, _ = m.Sr_and_dSr_ds(s - h, st)
    fd = (Sp - Sm) / (2 * h)
    smooth = np.abs((Sp - S) / h - (S - Sm) / h) <= 1e-2 * np.abs(fd) + 1e-12
    assert smooth.mean() > 0.8
    assert np.max(np.abs(dS - fd)[smooth] / (np.abs(fd[smooth]) + 1e-300)) < 1e-5
    # inverse: the fused Newton solves S_r(suction) = S_r to round-off and its derivative is 1 / capacity
    Sr = np.clip(S, 0.0, 1.0)
    out = m.evaluate(Sr, None, st)
    inner = (out["dsuction_dSr"] != 0)
    S_back, dS_back = m.Sr_and_dSr_ds(out["suction"], st)
    assert np.max(np.abs(S_back - Sr)[inner]) < 1e-13
    _close(out["dsuction_dSr"][inner], 1.0 / dS_back[inner], 1e-10, "ds/dSr = 1/(dSr/ds)")
    # p_cap, chi derivatives vs central differences in S_r (along each point's curve)
    k = 1e-6
    inside = inner & (Sr > 2 * k) & (Sr < 1 - 2 * k)
    op, om = m.evaluate(Sr + k, None, st), m.evaluate(Sr - k, None, st)
    for key, dkey in (("p_cap", "dp_cap_dSr"), ("chi", "dchi_dSr"), ("suction", "dsuction_dSr")):
        fd = (op[key] - om[key]) / (2 * k)
        d = out[dkey]
        ok = inside & (np.abs(d) > 0)
        rel = np.abs(fd[ok] - d[ok]) / (np.abs(d[ok]) + 1e-30)
        assert np.median(rel) < 1e-5 and np.mean(rel < 1e-3) > 0.9, (key, float(np.median(rel)))


def test_state_cache_is_reused_and_refreshed():
    m = random_model(seed=7, members=2)
    n = 300
    st = _states(m, n, 7)
    s = np.random.default_rng(1).uniform(100.0, 5000.0, n)
    a = m.Sr_and_dSr_ds(s, st)
    cache = st.__dict__.get("_fused_cache")
    assert cache is not None
    b = m.Sr_and_dSr_ds(s, st)
    assert st.__dict__["_fused_cache"] is cache and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # an in-place change of a member tensor or of the soil arrays invalidates it
    st.members[0]["E_rev"].mul_(0.5)
    c = m.Sr_and_dSr_ds(s, st)
    m.fast = False
    want = m.Sr_and_dSr_ds(s, st)
    m.fast = True
    _close(c[0], want[0], 1e-13) and _close(c[1], want[1], 1e-12)
    st.porosity[:] = 0.43
    d = m.Sr_and_dSr_ds(s, st)
    m.fast = False
    want = m.Sr_and_dSr_ds(s, st)
    m.fast = True
    _close(d[0], want[0], 1e-13); _close(d[1], want[1], 1e-12)
    # a new state from update carries no stale cache
    assert "_fused_cache" not in m.update(s, st).__dict__


def test_fused_single_point_and_empty_soil_rows():
    m = random_model(seed=8, members=3)
    st = m.initial_state(1, "wetting", 0.41, 22.0, 38.0)
    (S, dS), (Sr_, dSr_) = _both(m, lambda: m.Sr_and_dSr_ds(np.array([700.0]), st))
    _close(S, Sr_, 1e-13); _close(dS, dSr_, 1e-12)
    ef, er = _both(m, lambda: m.evaluate(np.array([0.5]), None, st))
    for k in KEYS:
        _close(ef[k], er[k], 1e-9, k)


def test_vg_one_pass_inverse_identical():
    vg = VanGenuchten(2.7e-4, 7.0, 1.23, 0.05)
    Sr = np.concatenate([[1.0], np.random.default_rng(0).uniform(0.06, 1.0, 500)])
    s, ds = vg.suction_and_dsuction_dSr(Sr)
    assert np.array_equal(s, vg.suction(Sr)) and np.array_equal(ds, vg.dsuction_dSr(Sr))
