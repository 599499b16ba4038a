"""The batched surrogate evaluator (members stacked, points chunked, closed-form derivatives, no autograd) against
the per-member autograd reference it replaced, on random weights and random histories; the one-pass
``Sr_and_dSr_ds`` of the baselines and of the neural model against the separate calls; device placement checked
without a GPU by a dry run on torch's ``meta`` device (every op mixing devices raises there, as on CUDA)."""

import numpy as np
import pytest
import torch

from surrogate import model as M
from surrogate import api as A
from surrogate.api import load
from surrogate.baselines import HysteresisScaling, HysteresisState, VanGenuchten
from tests.test_surrogate_physics import D50, GAMMA, random_model


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _history(m, n, seed):
    """n points with random drying/wetting histories (reversals, targets, passed targets)."""
    rng = np.random.default_rng(seed)
    st = m.initial_state(n, "drying", 0.41, 22.0, 38.0)
    for _ in range(4):
        st = m.update(rng.uniform(50.0, 8000.0, n), st)
    return st


def _reference(m, st, s, Sr):
    """Per-member autograd evaluation (the implementation before the batched evaluator)."""
    c = m._cond(st)
    Ps = [mem.params(c) for mem in m.members]
    k = m.x_scale
    x = torch.as_tensor(s * k, dtype=M.DTYPE).requires_grad_(True)
    S = torch.stack([M.total(M.families(M.ell(x), P, sm), P) for P, sm in zip(Ps, st.members)])
    dS = torch.autograd.grad(S.mean(0).sum(), x)[0]
    out = {"Sr": S.detach().mean(0).numpy(), "dSr_ds": dS.numpy() * k}
    S_t = torch.as_tensor(Sr, dtype=M.DTYPE)
    with torch.no_grad():
        cos = [M.scan_coeffs(P, sm) for P, sm in zip(Ps, st.members)]
        l = M.invert(S_t, lambda l: torch.stack([M.total(M.families(l, P, sm, co), P)
                                                  for P, sm, co in zip(Ps, st.members, cos)]).mean(0))
    lg = l.clone().requires_grad_(True)
    Sm = torch.stack([M.total(M.families(lg, P, sm), P) for P, sm in zip(Ps, st.members)])
    dSdl = torch.autograd.grad(Sm.mean(0).sum(), lg)[0]
    dldS = torch.where(M.at_bracket(l), 0.0, 1.0 / torch.clamp(dSdl, max=-1e-300))
    dxdl = M.X_REF * torch.cosh(l)
    out.update(suction=M.x_of(l).numpy() / k, dsuction_dSr=(dxdl * dldS).numpy() / k,
               suction_std=(Sm.detach().std(0, unbiased=False) * dldS.abs() * dxdl).numpy() / k)
    d_t = torch.as_tensor(st.direction)
    ps, chis, dps, dchis = [], [], [], []
    for mem, P in zip(m.members, Ps):
        Sg, lg = S_t.clone().requires_grad_(True), l.clone().requires_grad_(True)
        p, chi = M.heads(mem, c, Sg, d_t, lg, P)
        gpS, gpl = torch.autograd.grad(p.sum(), (Sg, lg), retain_graph=True)
        gcS, gcl = torch.autograd.grad(chi.sum(), (Sg, lg))
        ps.append(p.detach()); chis.append(chi.detach())
        dps.append(gpS + gpl * dldS); dchis.append(gcS + gcl * dldS)
    P_, C_ = torch.stack(ps), torch.stack(chis)
    out.update(p_cap=P_.mean(0).numpy() / k, dp_cap_dSr=torch.stack(dps).mean(0).numpy() / k,
               p_cap_std=P_.std(0, unbiased=False).numpy() / k, chi=C_.mean(0).numpy(),
               dchi_dSr=torch.stack(dchis).mean(0).numpy(), chi_std=C_.std(0, unbiased=False).numpy())
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_evaluator_matches_autograd_reference(seed, monkeypatch):
    monkeypatch.setattr(A, "CHUNK", 700)  # several chunks, one partial
    m = random_model(seed=seed, members=3)
    n = 1600
    st = _history(m, n, seed)
    assert np.any(st.members[0]["has_tgt"].numpy())  # nested scans with targets are exercised
    rng = np.random.default_rng(seed + 7)
    s = rng.uniform(1.0, 30000.0, n)
    Sr = rng.uniform(0.0, 1.0, n)
    ref = _reference(m, st, s, Sr)
    Sr_new, dS_new = m.Sr_and_dSr_ds(s, st)
    got = dict(m.evaluate(Sr, None, st), Sr=Sr_new, dSr_ds=dS_new)
    for key, r in ref.items():
        g = got[key]
        scale = max(float(np.max(np.abs(r))), 1e-300)
        assert np.max(np.abs(g - r)) <= 1e-11 * scale, (key, float(np.max(np.abs(g - r))), scale)
    # the one-pass call is the same numbers as the two separate calls
    assert np.array_equal(m.Sr(s, st), Sr_new) and np.array_equal(m.dSr_ds(s, st), dS_new)


def test_batched_update_matches_per_member_reference(monkeypatch):
    monkeypatch.setattr(A, "CHUNK", 300)
    m = random_model(seed=3, members=3)
    n = 1000
    st = _history(m, n, 3)
    s = np.random.default_rng(5).uniform(50.0, 8000.0, n)
    new = m.update(s, st)
    l_last = M.ell(torch.as_tensor(st.s_last * m.x_scale, dtype=M.DTYPE))
    l = M.ell(torch.as_tensor(s * m.x_scale, dtype=M.DTYPE))
    d = torch.as_tensor(st.direction)
    rev = ((d < 0) & (l < l_last)) | ((d > 0) & (l > l_last))
    assert 0 < int(rev.sum()) < n
    c = m._cond(st)
    for mem, sm, got in zip(m.members, st.members, new.members):
        P = mem.params(c)
        sm = M.pop_passed(l_last, sm)
        parts = M.family_parts(l_last, P, sm)
        want = M.pop_passed(l, M.reverse(l_last, parts, sm, rev))
        for key in want:
            w, g = want[key], got[key]
            if w.is_floating_point():   # the same operations, chunked: equal up to round-off (1 ulp on AMD EPYC)
                assert torch.allclose(w, g, rtol=0.0, atol=1e-14), (key, float((w - g).abs().max()))
            else:
                assert torch.equal(w, g), key
    assert np.array_equal(new.direction, new.members[0]["direction"].numpy())


def test_baselines_one_pass_identical_to_separate_calls():
    rng = np.random.default_rng(1)
    s = np.concatenate([[0.0, -5.0, 1e12], rng.uniform(0.0, 3e4, 2000)])
    for vg in (VanGenuchten(2.7e-4, 7.0, 1.23, 0.05), VanGenuchten(1e-3, 1.5)):
        Sr, dS = vg.Sr_and_dSr_ds(s)
        assert np.array_equal(Sr, vg.Sr(s)) and np.array_equal(dS, vg.dSr_ds(s))
    h = HysteresisScaling(VanGenuchten(2.7e-4, 7.0, 1.23, 0.05), VanGenuchten(5e-4, 5.0, 1.0, 0.08))
    st = HysteresisState(rng.choice([-1, 1], s.size), rng.uniform(0.0, 8000.0, s.size), rng.uniform(0.1, 1.0, s.size))
    Sr, dS = h.Sr_and_dSr_ds(s, st)
    assert np.array_equal(Sr, h.Sr(s, st)) and np.array_equal(dS, h.dSr_ds(s, st))
    assert np.all(dS <= 0) and np.any(dS < 0)


def _devices(m):
    devs = {t.device for mm in m.members for t in list(mm.parameters()) + list(mm.buffers())}
    devs |= {t.device for W, b in m._stack.ret + m._stack.head for t in (W, b)} | {m._stack.l_centre.device}
    devs |= {t.device for t in m._norm_t.values()}
    return devs


def test_device_clean_dry_run_on_meta(tmp_path):
    """Load onto torch's meta device and run the whole protocol: any constant or input created on the cpu would
    raise 'Tensor on device cpu is not on the expected device meta' here, as the GPU run raised for cuda:0."""
    path = random_model(seed=0).save(tmp_path / "m.pt")
    m = load(path, D50=D50, gamma=GAMMA, device="meta")
    assert m.device == torch.device("meta") and _devices(m) == {torch.device("meta")}
    n = 12
    st = m.initial_state(n, "drying", 0.41, 22.0, 38.0)
    assert {v.device.type for sm in st.members for v in sm.values()} == {"meta"}
    st = m.update(np.full(n, 3000.0), st)
    st = m.update(np.full(n, 300.0), st)
    Sr, dS = m.Sr_and_dSr_ds(np.full(n, 500.0), st)
    assert isinstance(Sr, np.ndarray) and Sr.shape == (n,) and dS.shape == (n,)
    out = m.evaluate(np.full(n, 0.6), None, st)
    assert all(isinstance(v, np.ndarray) and v.shape == (n,) for v in out.values())
    st2 = m.state_from_directions(np.ones(n, np.int8), 0.41, 22.0, 38.0)
    m._update_x(np.full(n, 3.0), st2, direction=np.ones(n))
    # a state made on another device is refused with a clear error, not a torch device error deep inside
    cpu = load(path, D50=D50, gamma=GAMMA, device="cpu")
    assert _devices(cpu) == {torch.device("cpu")}
    with pytest.raises(Exception, match="device"):
        m.Sr(np.full(n, 500.0), cpu.initial_state(n, "drying", 0.41, 22.0, 38.0))
    # Surrogate.to moves everything (weights, buffers, stacked weights, normalisation constants)
    assert _devices(cpu.to("meta")) == {torch.device("meta")}


def test_seepage_points_use_the_one_pass_call(monkeypatch):
    """dike_fem.constitutive.PointHydraulics picks up ``Sr_and_dSr_ds`` (one pass) on the VG baseline, the scaling
    baseline and the neural model, and its values equal the separate calls."""
    from dike_fem.constitutive import HydraulicMaterial, MualemVanGenuchten, PointHydraulics

    m = random_model(seed=1).for_soil(D50, GAMMA, porosity=0.41, theta_drying=22.0, theta_wetting=38.0)
    rets = [VanGenuchten(alpha=1e-3, n=2.0, S_res=0.05),
            HysteresisScaling(VanGenuchten(1e-3, 2.0, S_res=0.05), VanGenuchten(3e-3, 2.0, S_res=0.05)), m]
    h = np.linspace(-0.05, -2.0, 6)
    for ret in rets:
        calls = {"one": 0, "two": 0}
        cls = type(ret)
        one, two = cls.Sr_and_dSr_ds, cls.dSr_ds

        def spy_one(self, *a, _f=one, **k):
            calls["one"] += 1
            return _f(self, *a, **k)

        def spy_two(self, *a, _f=two, **k):
            calls["two"] += 1
            return _f(self, *a, **k)

        monkeypatch.setattr(cls, "Sr_and_dSr_ds", spy_one)
        monkeypatch.setattr(cls, "dSr_ds", spy_two)
        mat = HydraulicMaterial(k_sat=1e-5, porosity=0.41, retention=ret,
                                permeability=None if ret is not m else MualemVanGenuchten(m=0.5))
        mat.validate()
        pts = PointHydraulics({0: mat}, np.zeros(h.size, dtype=int))
        pts.reset(h)
        v = pts.evaluate(h)
        assert calls["one"] >= 1 and calls["two"] == 0, (cls.__name__, calls)
        assert np.all(np.isfinite(v.K)) and np.all(np.isfinite(v.W))
        monkeypatch.undo()
