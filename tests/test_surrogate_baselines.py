"""van Genuchten and Kool-Parker hysteresis scaling baselines (surrogate.baselines)."""

import math

import numpy as np
import pytest

from rev2dike.errors import InputError
from surrogate.baselines import HysteresisScaling, HysteresisState, VanGenuchten


def _model():
    # thesis-like drying curve (alpha = 0.27 1/kPa, n = 7, m = 1.23) and a wetting curve at lower suction
    return HysteresisScaling(VanGenuchten(0.27e-3, 7.0, 1.23, 0.02), VanGenuchten(0.55e-3, 5.0, 1.0, 0.0))


def test_vg_values_derivative_inverse():
    vg = VanGenuchten(0.27e-3, 7.0, 1.23, 0.05)
    s = np.geomspace(1.0, 1e5, 400)
    Sr = vg.Sr(s)
    assert Sr[0] == pytest.approx(1.0, abs=1e-6) and Sr[-1] == pytest.approx(0.05, abs=1e-6)
    assert np.all(np.diff(Sr) <= 0)
    h = 1e-6 * s
    fd = (vg.Sr(s + h) - vg.Sr(s - h)) / (2 * h)
    np.testing.assert_allclose(vg.dSr_ds(s), fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    mid = (Sr > 0.06) & (Sr < 0.999)
    np.testing.assert_allclose(vg.suction(Sr[mid]), s[mid], rtol=1e-6)
    assert VanGenuchten(1e-3, 2.0).m == pytest.approx(0.5)


def test_vg_fit_recovers_parameters():
    true = VanGenuchten(0.27e-3, 7.0, 1.23, 0.03)
    rng = np.random.default_rng(0)
    s = np.geomspace(500, 3e4, 80)
    Sr = true.Sr(s) + rng.normal(0, 1e-3, s.size)
    fit = VanGenuchten.fit(s, np.clip(Sr, 0, 1))
    assert np.max(np.abs(fit.Sr(s) - true.Sr(s))) < 5e-3
    assert fit.alpha == pytest.approx(true.alpha, rel=0.1)


def test_vg_bad_input():
    with pytest.raises(InputError, match="n = 0.5"):
        VanGenuchten(1e-3, 0.5)
    with pytest.raises(InputError, match="alpha"):
        VanGenuchten(-1.0, 2.0)
    with pytest.raises(InputError, match="Sr"):
        VanGenuchten(1e-3, 2.0).suction(np.array([1.2]))


def test_scaling_main_branches_and_bounds():
    m = _model()
    s = np.geomspace(10.0, 1e5, 300)
    dry = HysteresisState.initial(s.size, "drying")
    wet = HysteresisState.initial(s.size, "wetting")
    np.testing.assert_allclose(m.Sr(s, dry), m.drying.Sr(s), atol=1e-12)
    np.testing.assert_allclose(m.Sr(s, wet), m.wetting.Sr(s), atol=1e-12)
    # scanning curves from many reversal points, on a dense grid: inside the loop and monotone
    srev = np.geomspace(1e3, 3e4, 12)
    for branch_rev, direction in ((m.drying, 1), (m.wetting, -1)):
        st = HysteresisState(np.full(srev.size, direction), srev, branch_rev.Sr(srev))
        S = np.stack([m.Sr(np.full(srev.size, x), st) for x in s])        # (grid, curves)
        assert np.all(S <= m.drying.Sr(s)[:, None] + 1e-12)
        assert np.all(S >= m.wetting.Sr(s)[:, None] - 1e-12)
        assert np.all(np.diff(S, axis=0) <= 1e-15)
        np.testing.assert_allclose(m.Sr(srev, st), st.Sr_rev, atol=1e-12)  # passes through the reversal point


def test_scaling_derivative_matches_fd():
    m = _model()
    srev = np.full(50, 5e3)
    st = HysteresisState(np.where(np.arange(50) % 2 == 0, 1, -1), srev, 0.5 * (m.drying.Sr(srev) + m.wetting.Sr(srev)))
    s = np.geomspace(500, 2e4, 50)
    h = 1e-6 * s
    fd = (m.Sr(s + h, st) - m.Sr(s - h, st)) / (2 * h)
    np.testing.assert_allclose(m.dSr_ds(s, st), fd, rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(m.suction(m.Sr(s, st), st), s, rtol=1e-6)


def test_scaling_update_records_reversals():
    m = _model()
    st = HysteresisState.initial(3, "drying", s0=100.0)
    path = [2e3, 5e3, 8e3, 6e3, 3e3, 4e3]  # dry, dry, dry, wet (reversal at 8e3), wet, dry (reversal at 3e3)
    for x in path:
        prev = st
        st = m.update(np.full(3, x), st)
    assert np.all(st.direction == -1)
    np.testing.assert_allclose(st.s_rev, 3e3)
    assert np.all(prev.direction == 1) and np.allclose(prev.s_rev, 8e3)
    np.testing.assert_allclose(prev.Sr_rev, m.drying.Sr(8e3))
    assert np.all(m.Sr(np.full(3, 4e3), st) < m.drying.Sr(4e3))


def test_scaling_fit_and_state_errors():
    m = _model()
    s = np.geomspace(300, 3e4, 60)
    ss = np.concatenate([s, s])
    Sr = np.concatenate([m.drying.Sr(s), m.wetting.Sr(s)])
    d = np.concatenate([-np.ones(60), np.ones(60)])
    fit = HysteresisScaling.fit(ss, Sr, d)
    assert np.max(np.abs(fit.drying.Sr(s) - m.drying.Sr(s))) < 1e-3
    assert np.max(np.abs(fit.wetting.Sr(s) - m.wetting.Sr(s))) < 1e-3
    with pytest.raises(InputError, match="direction"):
        HysteresisState(np.array([0]), np.array([0.0]), np.array([1.0]))
    with pytest.raises(InputError, match="branch"):
        HysteresisState.initial(3, "sideways")


def test_vg_fit_of_a_rising_branch_stays_a_valid_model():
    # suction rising with S_r (small REV cells, data/README.md) drives the least-squares fit towards n -> 1 and
    # m -> inf (unbounded: n = 1.0000000000000264, m = 4.2e12 here; in leave-one-case-out on a dense REV dataset
    # exp(p1) underflowed to n = 1.0 exactly and the fit raised "n = 1.0: expected > 1"); the bounded transforms
    # keep n > 1 and m finite, and the model evaluates and inverts finitely
    s = np.array([1000.0, 1200, 1500, 1800, 2100, 2400])
    Sr = np.array([0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    vg = VanGenuchten.fit(s, Sr)
    assert vg.n > 1.0 + 1e-7 and vg.m <= math.exp(6.0) + 1e-9 and math.isfinite(vg.alpha) and vg.alpha > 0
    out = vg.Sr(np.geomspace(10.0, 1e6, 50))
    assert np.all(np.isfinite(out)) and np.all((out >= 0) & (out <= 1))
