"""Hard cases of the hysteretic surrogate (issue #10): inputs a seepage solver really produces at its quadrature
points. Each must give finite, physical output or stop with a clear :class:`InputError` -- never NaN out.

* a reversal at every evaluation (suction oscillating at every step, large and tiny amplitudes): S_r stays in
  [0, 1], between the main wetting and drying curves, dS_r/ds <= 0 and finite, the direction flips each time;
* S_r exactly 0 and 1 through the inverse map (suction, p_cap, chi and their derivatives);
* huge suctions (up to 1e300 Pa, far outside any training envelope): finite, monotone, flagged out of envelope;
* NaN / inf inputs on every public entry point: an ``InputError`` that names the input.

The models: random production-shaped ensembles made with ``surrogate`` APIs only (no data,
``surrogate.cases._random_model``: arbitrary weights exercise the built-in physics, not a fitted curve) and, when
present, the shipped ``data/model.pt``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from rev2dike.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "data" / "model.pt"
D50, GAMMA = 5e-5, 0.072
TOL = 1e-9   # float64 model: inequalities hold to round-off


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _models():
    out = [pytest.param("random0", id="random-seed0"), pytest.param("random3", id="random-seed3")]
    out.append(pytest.param("shipped", id="shipped-model",
                            marks=pytest.mark.skipif(not SHIPPED.exists(), reason="no data/model.pt")))
    return out


_CACHE: dict = {}


def _get(name):
    """(model, soil kwargs for initial_state) -- the shipped model on its own training soil."""
    if name not in _CACHE:
        if name.startswith("random"):
            from surrogate.cases import _random_model

            m = _random_model(int(name[-1]), members=3)
            soil = dict(porosity=0.41, theta_drying=22.0, theta_wetting=38.0)
        else:
            from surrogate.api import load

            m = load(SHIPPED, D50=D50, gamma=GAMMA)
            soil = dict(porosity=m.soil["porosity"], theta_drying=m.soil["theta_drying"],
                        theta_wetting=m.soil["theta_wetting"])
        _CACHE[name] = (m, soil)
    return _CACHE[name]


def _main_curves(m, soil, s):
    return (m.Sr(s, m.initial_state(s.size, "drying", **soil)),
            m.Sr(s, m.initial_state(s.size, "wetting", **soil)))


def _assert_physical(m, soil, s, st, where):
    S, dS = m.Sr_and_dSr_ds(s, st)
    assert np.all(np.isfinite(S)) and np.all(np.isfinite(dS)), f"non-finite S_r or dS_r/ds at {where}"
    assert np.all((S >= -TOL) & (S <= 1 + TOL)), f"S_r outside [0, 1] at {where}: {S.min()}, {S.max()}"
    assert np.all(dS <= TOL), f"positive dS_r/ds at {where}: {dS.max()}"
    Sd, Sw = _main_curves(m, soil, s)
    assert np.all(S <= Sd + TOL) and np.all(S >= Sw - TOL), (
        f"scanning curve leaves the main loop at {where}: by {max((S - Sd).max(), (Sw - S).max()):.3g}")
    return S


@pytest.mark.parametrize("name", _models())
def test_reversal_at_every_evaluation_stays_inside_the_main_loop(name):
    m, soil = _get(name)
    rng = np.random.default_rng(7)
    n, steps = 48, 120
    st = m.initial_state(n, "drying", **soil)
    s = np.geomspace(50.0, 2e4, n)          # each point at its own suction, 2.6 decades
    st = m.update(s, st)                    # first converged state: no history yet, no reversal
    assert np.all(st.direction == -1)
    s_rev = np.full(n, np.nan)
    for k in range(steps):
        # the suction turns at every step: up on even steps (drying), down on odd (wetting); amplitudes from a
        # quarter decade down to 1e-9 relative (numerically tiny loops) -- every point reverses every time
        amp = 10.0 ** rng.uniform(-9, -0.6, n)
        sign = 1.0 if k % 2 == 0 else -1.0
        s_prev, S_prev, st_prev = s, m.Sr(s, st), st
        s = np.clip(s * (1.0 + sign * amp), 1.0, 1e6)
        st = m.update(s, st)
        if k > 0:
            assert np.all(st.direction == (-1 if sign > 0 else 1)), f"step {k}: direction did not flip everywhere"
            # where the new scan does not pass the earlier reversal (no loop closure), it starts where the old
            # curve was at the reversal point: S_r does not jump at a reversal
            # (restricted to scans that still hold their target: after a loop closure S_r jumps, see
            # test_no_jump_at_a_reversal_after_a_loop_closure)
            had_tgt = np.stack([mem["has_tgt"].numpy() for mem in st_prev.members]).all(0)
            inner = ((s - s_prev) * (s_rev - s) > 0) & had_tgt
            np.testing.assert_allclose(m.Sr(s_prev, st)[inner], S_prev[inner], atol=1e-9,
                                       err_msg=f"S_r jumps at the reversal of step {k}")
        if k % 10 == 1:
            # step-size independence (the adaptive stepper of dike_fem may split a step): reaching s in 4 monotone
            # sub-steps gives the same curve as one step, loop closures included
            sub = st_prev
            for f in (0.25, 0.5, 0.75, 1.0):
                sub = m.update(s_prev + f * (s - s_prev), sub)
            probe = s_prev + 0.5 * (s - s_prev)
            np.testing.assert_allclose(m.Sr(probe, sub), m.Sr(probe, st), atol=1e-9,
                                       err_msg=f"sub-stepping changes the curve at step {k}")
            np.testing.assert_array_equal(sub.direction, st.direction)
        s_rev = s_prev
        S = _assert_physical(m, soil, s, st, f"step {k}")
        if k % 20 == 0:   # the inverse map and the heads on the scanning curves (dike_fem reads these)
            out = m.evaluate(np.clip(S, 0, 1), state=st)
            for key in ("suction", "p_cap", "chi", "dsuction_dSr", "dp_cap_dSr", "dchi_dSr"):
                assert np.all(np.isfinite(out[key])), f"non-finite {key} at step {k}"
            assert np.all((out["chi"] >= -TOL) & (out["chi"] <= 1 + TOL))
            # the inverse on the state's curve gives back its suction (where the curve is not flat)
            steep = -m.dSr_ds(s, st) * s > 1e-3
            np.testing.assert_allclose(out["suction"][steep], s[steep], rtol=1e-4)
    # the reversal memory is bounded: one reversal and one target per family (no stack that grows per step)
    for mem in st.members:
        for key, v in mem.items():
            assert v.shape[0] == n and v.ndim <= 2, (key, v.shape)


@pytest.mark.parametrize("name", _models())
def test_no_jump_at_a_reversal_after_a_loop_closure(name):
    m, soil = _get(name)
    # dry to 3 kPa, wet to 1, dry to 2, wet to 0.8 (passes the reversal at 1 kPa: loop 1-2 kPa closed and popped),
    # dry to 1.5: a drying scan from 0.8 kPa; now reverse at 1.5 kPa. The new wetting scan starts on the point:
    # S_r(1.5 kPa) is unchanged by the reversal and S_r is continuous just past it. (The first version of this test
    # evaluated S_r(1.5 kPa) after wetting on to 0.75 kPa: that passes the reversal at 0.8 kPa, which closes the
    # 0.8-1.5 loop and erases the 1.5 kPa reversal too, so the model is rightly back on the outer curve there.)
    st = m.initial_state(1, "drying", **soil)
    for s in (3000.0, 1000.0, 2000.0, 800.0, 1500.0):
        st = m.update(np.array([s]), st)
    S_before = m.Sr(np.array([1500.0]), st)[0]
    st2 = m.update(np.array([1499.0]), st)
    assert m.Sr(np.array([1500.0]), st2)[0] == pytest.approx(S_before, abs=1e-9)
    assert abs(m.Sr(np.array([1499.0]), st2)[0] - S_before) < 1e-4
    # and the memory is path independent: one step to 0.75 kPa = the same path walked in 200 steps
    one = m.update(np.array([750.0]), st)
    walked = st
    for s in np.linspace(1500.0, 750.0, 200)[1:]:
        walked = m.update(np.array([s]), walked)
    assert m.Sr(np.array([750.0]), one)[0] == pytest.approx(m.Sr(np.array([750.0]), walked)[0], abs=1e-9)


@pytest.mark.parametrize("name", _models())
def test_Sr_exactly_0_and_1(name):
    m, soil = _get(name)
    S = np.array([0.0, 1.0, 0.0, 1.0])
    states = {"drying": m.initial_state(4, "drying", **soil), "wetting": m.initial_state(4, "wetting", **soil)}
    scan = m.update(np.full(4, 3000.0), m.initial_state(4, "drying", **soil))
    states["scan"] = m.update(np.full(4, 800.0), scan)          # a wetting scan after a reversal
    for b, st in states.items():
        out = m.evaluate(S, state=st)
        for key, v in out.items():
            if key != "ood":
                assert np.all(np.isfinite(v)), f"{b}: non-finite {key} at S_r in {{0, 1}}: {v}"
        # p_cap vanishes at both ends (Eq. 5.16: no meniscus when dry or full), chi stays in [0, 1]
        assert np.max(np.abs(out["p_cap"])) < 1e-6 * max(1.0, np.max(np.abs(m.evaluate(np.full(4, 0.5),
                                                                                      state=st)["p_cap"]))), b
        assert np.all((out["chi"] >= 0) & (out["chi"] <= 1)), b
        # suction is ordered: the dry end needs at least the suction of the full end
        assert out["suction"][0] >= out["suction"][1], b
        assert np.all(m.chi(S, state=st) == out["chi"])
    # just outside [0, 1] is refused with the field named (a seepage solver must clip, not pass 1 + 1e-12)
    for bad in (-1e-12, 1.0 + 1e-12):
        with pytest.raises(InputError, match=r"Sr.*\[0, 1\]"):
            m.evaluate(np.array([0.5, bad, 0.5, 0.5]), state=states["drying"])


@pytest.mark.parametrize("name", _models())
def test_huge_suctions_stay_finite_monotone_and_flagged(name):
    m, soil = _get(name)
    s = np.array([1e4, 1e6, 1e9, 1e12, 1e15, 1e20, 1e100, 1e300])
    for b in ("drying", "wetting"):
        st = m.initial_state(s.size, b, **soil)
        S, dS = m.Sr_and_dSr_ds(s, st)
        assert np.all(np.isfinite(S)) and np.all(np.isfinite(dS)), (b, S, dS)
        assert np.all((S >= 0) & (S <= 1)), (b, S)
        assert np.all(np.diff(S) <= TOL), (b, S)
        assert np.all(dS <= 0), (b, dS)
        # the hysteresis update with a huge suction, then back to an ordinary one: finite, inside the loop
        st2 = m.update(s, st)
        st3 = m.update(np.full(s.size, 2000.0), st2)
        _assert_physical(m, soil, np.full(s.size, 2000.0), st3, f"{b}: back from huge suction")
        x = s * D50 / GAMMA
        ood = m.out_of_distribution(st, x=x)
        assert np.all(ood[x > 2 * m.envelope["x_max"]]), "a suction far above the training envelope is not flagged"


@pytest.mark.parametrize("name", _models())
def test_nan_and_inf_inputs_are_input_errors_never_nan_out(name):
    m, soil = _get(name)
    st = m.initial_state(3, "drying", **soil)
    st = m.update(np.array([100.0, 1000.0, 5000.0]), st)
    before = {k: v.clone() for k, v in st.members[0].items()}
    for bad in (np.nan, np.inf, -np.inf):
        s = np.array([1000.0, bad, 200.0])
        for fn in (m.Sr, m.dSr_ds, m.Sr_and_dSr_ds, m.update):
            with pytest.raises(InputError, match=r"\bs\b.*finite"):
                fn(s, st)
        Sr = np.array([0.5, bad, 0.2])
        for fn in (m.suction, m.p_cap, m.chi):
            with pytest.raises(InputError, match=r"Sr.*finite"):
                fn(Sr, state=st)
        with pytest.raises(InputError, match=r"Sr.*finite"):
            m.evaluate(Sr, state=st)
    # a failed update leaves the state as it was (it is not half-written)
    for k, v in st.members[0].items():
        assert torch.equal(v, before[k]), k
    # bad soil: NaN porosity, angles outside [0, 180]
    with pytest.raises(InputError, match="porosity"):
        m.initial_state(2, "drying", porosity=np.nan, theta_drying=25.0, theta_wetting=40.0)
    with pytest.raises(InputError, match="porosity"):
        m.evaluate(np.array([0.5, 0.5, 0.5]), porosity=np.array([0.4, np.nan, 0.4]), state=st)
    with pytest.raises(InputError, match="theta_wetting"):
        m.initial_state(2, "drying", porosity=0.4, theta_drying=25.0, theta_wetting=np.nan)
    # wrong length (one value per state point)
    with pytest.raises(InputError, match=r"\bs\b.*shape"):
        m.Sr(np.array([1.0, 2.0]), st)
