"""Hard cases of the dike solver (issue #10), CI size (1-D columns, a coarse slope): each passes with its physics
checked or stops with a clear :class:`InstabilityError` that names the step, the time and the place; no NaN.

* infiltration into very dry soil: a Richards column at a suction at the dry end of the retention range under a
  rain five times the saturated conductivity -- converges by step cutting (mass balance closed, ponding), and
  past what the stepper can do stops at step 1 with the diagnosis, the state kept;
* strength reduction at the failure point: the coarse Griffiths & Lane slope at F just below and just above its
  FoS bracket -- the failure criterion classifies both the same way again, a failed trial leaves the committed
  state untouched and finite;
* a hysteresis reversal at every time step: the boundary suction oscillates at each step; the per-point
  hysteresis state flips, S_r stays in [0, 1] and inside the main loop, the water balance closes
  (van Genuchten scaling hysteresis and the neural surrogate).
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

import dike_fem._dolfinx  # noqa: F401  (mpi4py before dolfinx)
from mpi4py import MPI
import dolfinx
# before any form is compiled: FEMExternalOperator registers new UFL types, and UFL's MultiFunction handler tables
# built earlier (a seepage form compiled on a cold JIT cache) are too short for them -> IndexError in
# ufl.corealg.map_dag when the mechanics is built later in the same process (see the issue #10 report)
import dolfinx_external_operator  # noqa: F401

from dike_fem.constitutive import GAMMA_W, HydraulicMaterial, MualemVanGenuchten
from dike_fem.scenarios import HydraulicScenario, RainEvent
from dike_fem.seepage import RichardsSolver, SeepageBoundaries, SeepageOptions
from dike_fem.seepage_cases import facet_tags
from rev2dike.errors import InstabilityError
from surrogate.baselines import HysteresisScaling, VanGenuchten

L = 1.0
K_SAT = 1e-5
RAIN = 5e-5                    # 180 mm/h = 5 K_sat: the surface ponds at once


def _column(n=40):
    mesh = dolfinx.mesh.create_interval(MPI.COMM_WORLD, n, [0.0, L])
    ft = facet_tags(mesh, {1: lambda x: np.isclose(x[0], 0.0), 2: lambda x: np.isclose(x[0], L)})
    return mesh, ft


def _dry_sand():
    return HydraulicMaterial(k_sat=K_SAT, porosity=0.4, name="dry sand",
                             retention=VanGenuchten(alpha=3.0 / GAMMA_W, n=2.5, S_res=0.05))


def _rain_solver(h0, t_end=3600.0, **opt):
    mesh, ft = _column()
    sc = HydraulicScenario(t_end=t_end, rain=RainEvent(RAIN, t_end, start=0.0))
    o = dict(dt_initial=60.0, dt_max=120.0, h_pond=0.0)
    o.update(opt)
    return RichardsSolver(mesh, {None: _dry_sand()}, facet_tags=ft, boundaries=SeepageBoundaries(rain=(2,)),
                          scenario=sc, initial=h0, options=SeepageOptions(**o))


def _finite_state(s):
    assert np.all(np.isfinite(s.h.x.array)), "non-finite head"
    f = s.quadrature_fields()
    for k in ("h", "suction", "Sr", "theta"):
        assert np.all(np.isfinite(f[k].x.array)), f"non-finite {k}"
    Sr = f["Sr"].x.array
    assert np.all((Sr >= 0) & (Sr <= 1)), (Sr.min(), Sr.max())
    return f


# ----------------------------------------------------------------------------------- infiltration into dry soil


@pytest.mark.parametrize("h0", [-100.0, -1000.0], ids=["s=1MPa", "s=10MPa"])
def test_strong_rain_on_very_dry_soil_converges_by_step_cutting(h0):
    # h0 = -1000 m: S_e = 1e-7.5 of this sand, K_r ~ 1e-20: the first step from dt = 60 s fails (Newton and Picard
    # diverge at the rain surface) and is cut until the front can be resolved, then dt grows back (to 18-33 s,
    # limited by the sharp front moving into the dry sand; measured with the default conductivity "loglinear")
    s = _rain_solver(h0)
    s.run()
    assert len(s.failures) >= 4, "the dry start was expected to need step cuts"
    assert {f["linearization"] for f in s.failures} == {"newton", "picard"}
    assert all(f["where"] is not None and f["where"][2] == "rain surface" for f in s.failures[:2])
    dts = [r.dt for r in s.history]
    assert max(dts) >= 10.0 and max(dts) >= 1e3 * min(dts)       # recovered after the cuts
    assert s.t == pytest.approx(3600.0)
    f = _finite_state(s)
    # the water balance closes (mixed form) and the rain that did not infiltrate ran off (ponding at h = 0)
    assert abs(s.mass_balance_error()) < 1e-9
    fallen, infil = s.cumulative_inflow["rain fallen"], s.cumulative_inflow["rain surface"]
    assert fallen == pytest.approx(RAIN * 3600.0, rel=1e-9)
    assert K_SAT * 3600.0 <= infil < fallen                        # ponded: at least K_sat t (Philip), some runoff
    top = np.isclose(s.zdof, L)
    assert np.all(np.abs(s.h.x.array[top]) <= 1e-9)               # ponded surface held at h_pond = 0
    # a wetting front: wet at the top, still at the initial head at the bottom, head monotone in between
    order = np.argsort(s.zdof)
    z, h = s.zdof[order], s.h.x.array[order]
    assert h[0] == pytest.approx(h0, rel=1e-6)
    assert np.all(np.diff(h) >= -1e-6 * abs(h0))
    assert np.all(h[z >= 0.9 * L] > -1.0)                           # the front left the surface (measured ~0.27 m)
    assert f["Sr"].x.array.max() > 0.9                             # saturated near the top (initial S_r 0.05)


def test_strong_rain_on_a_surrogate_soil_at_the_dry_end_of_its_envelope():
    # the neural surrogate as the retention law, the column at the largest trained suction (x = s D50/gamma =
    # x_max: 57.6 kPa here), rain 5 K_sat; the envelope check is strict (surrogate_ood = "error"): the run must
    # converge inside the envelope (wetting only lowers the suction) with the water balance closed
    import torch

    from dike_fem.constitutive import SurrogateRetention
    from surrogate.cases import _random_model

    torch.set_num_threads(1)
    ret = SurrogateRetention(_random_model(2, members=3, jitter=0.1), porosity=0.40)
    h0 = -(ret.x_max_trained / ret.x_scale) / GAMMA_W
    mat = HydraulicMaterial(k_sat=K_SAT, porosity=0.40, retention=ret, permeability=MualemVanGenuchten(0.55),
                            name="surrogate")
    mesh, ft = _column()
    sc = HydraulicScenario(t_end=3600.0, rain=RainEvent(RAIN, 3600.0, start=0.0))
    s = RichardsSolver(mesh, {None: mat}, facet_tags=ft, boundaries=SeepageBoundaries(rain=(2,)), scenario=sc,
                       initial=h0, options=SeepageOptions(dt_initial=60.0, dt_max=120.0, h_pond=0.0,
                                                          surrogate_ood="error"))
    s.run()
    assert s.t == pytest.approx(3600.0) and len(s.failures) >= 2      # the dry start needed step cuts
    f = _finite_state(s)
    assert np.all(np.isfinite(f["chi"].x.array)) and np.all((f["chi"].x.array >= 0) & (f["chi"].x.array <= 1))
    ood = next(iter(s.summary()["surrogate_ood"].values()))
    assert ood["n_ood_max"] == 0 and ood["x_max"] <= ret.x_max_trained * (1 + 1e-9)
    assert abs(s.mass_balance_error()) < 1e-9
    assert s.cumulative_inflow["rain surface"] > 0


@functools.lru_cache(maxsize=None)    # shared by the two tests below
def _infiltrated(h0, n, conductivity="loglinear"):
    mesh, ft = _column(n)
    sc = HydraulicScenario(t_end=3600.0, rain=RainEvent(RAIN, 3600.0, start=0.0))
    s = RichardsSolver(mesh, {None: _dry_sand()}, facet_tags=ft, boundaries=SeepageBoundaries(rain=(2,)),
                       scenario=sc, initial=h0, options=SeepageOptions(dt_initial=60.0, dt_max=120.0, h_pond=0.0,
                                                                       conductivity=conductivity))
    s.run()
    assert abs(s.mass_balance_error()) < 1e-7
    return s.cumulative_inflow["rain surface"]


# conductivity = "gauss" (the default before issue #8, kept as an option): K of the head interpolated at the Gauss
# points is ~0 in a cell between a ponded node and a dry one; the front never leaves the surface node
_GAUSS_BLOCKED = pytest.mark.xfail(strict=True, raises=AssertionError,
                                   reason="known limitation of conductivity='gauss' (issue #8): K(h_q) ~ 0 in a cell "
                                          "between a ponded node and a dry one; the infiltration is the lumped storage "
                                          "of the surface node. Fixed by the default 'loglinear' (and 'interpolated')")


@pytest.mark.parametrize("h0,n,conductivity", [
    (-1.0, 40, "loglinear"), (-10.0, 40, "loglinear"), (-100.0, 40, "loglinear"), (-100.0, 160, "loglinear"),
    (-100.0, 40, "interpolated"),
    (-1.0, 40, "gauss"), pytest.param(-10.0, 40, "gauss", marks=_GAUSS_BLOCKED),
    pytest.param(-100.0, 40, "gauss", marks=_GAUSS_BLOCKED), pytest.param(-100.0, 160, "gauss", marks=_GAUSS_BLOCKED)],
    ids=lambda v: str(v))
def test_ponded_infiltration_is_at_least_K_sat_t(h0, n, conductivity):
    # under ponding the infiltration rate of a homogeneous column decreases towards K_sat and never below it
    # (Philip 1957; Green-Ampt: i = K_sat (1 + psi_f dtheta / F)): I(1 h) >= K_sat * 3600 s = 36 mm; the rain
    # (180 mm) bounds it above. Measured (2-core CPU, docs/seepage.md "Conductivity"): loglinear 78.3 / 84.2 /
    # 84.4 mm from s0 = 10 kPa / 98 kPa / 1 MPa on 40 cells, 84.4 mm from 1 MPa on 160; interpolated 86.9 mm
    # (1 MPa, 40 cells); gauss 78 mm from 10 kPa but 24 mm (98 kPa) and 4.7 / 1.2 / 0.30 mm (1 MPa, 40 / 160 / 640
    # cells) -- blocked at every mesh.
    infil = _infiltrated(h0, n, conductivity)
    assert K_SAT * 3600.0 <= infil <= RAIN * 3600.0, f"infiltrated {infil * 1e3:.3g} mm in 1 h"


def test_ponded_infiltration_converges_with_the_mesh():
    # the default conductivity: from s0 = 1 MPa the infiltrated depth changes by < 1 % from 40 to 160 cells
    # (measured 84.4 and 84.4 mm, 84.3 on 640; gauss: 4.7 and 1.2 mm)
    i40, i160 = _infiltrated(-100.0, 40, "loglinear"), _infiltrated(-100.0, 160, "loglinear")
    assert i160 == pytest.approx(i40, rel=1e-2)


def test_drier_than_the_stepper_can_take_stops_at_step_1_with_the_diagnosis():
    # h0 = -1e4 m (s ~ 98 MPa): the first Newton update at the rain surface exceeds the divergence guard at
    # every dt down to dt_min -> InstabilityError naming the step, the time, the place and why; nothing accepted
    s = _rain_solver(-1.0e4)
    with pytest.raises(InstabilityError) as ei:
        s.run()
    e = ei.value
    msg = str(e)
    assert e.step == 1
    assert "t = 0 s" in msg and "x = (1) m" in msg and "rain surface" in msg and "dry sand" in msg
    assert "dt_min" in msg and "diverging" in msg
    assert s.t == 0.0 and len(s.history) == 0
    np.testing.assert_array_equal(s.h.x.array, -1.0e4)            # the accepted (initial) state is kept
    _finite_state(s)


def test_newton_max_update_damps_a_very_dry_start():
    # with the update capped at 1000 m per iteration the -1e4 m column converges (checked with the guard applied
    # to the clipped update: 90 steps, mass balance 3e-12)
    s = _rain_solver(-1.0e4, newton_max_update=1000.0, newton_max_it=30)
    s.run()
    assert abs(s.mass_balance_error()) < 1e-9


def test_after_a_failed_run_the_water_volume_is_that_of_the_accepted_state():
    # volume() and mass_balance_error() after an InstabilityError must describe the kept (accepted) state, not
    # the last failed trial (measured: V = 0.0590 instead of 0.0457 m, mass balance error 1.0)
    s = _rain_solver(-2.0, dt_initial=600.0, dt_max=600.0, dt_min=300.0, newton_max_it=2, picard_max_it=2)
    V0 = s.volume()
    with pytest.raises(InstabilityError, match="Picard did not converge"):
        s.run()
    assert s.t == 0.0
    np.testing.assert_array_equal(s.h.x.array, -2.0)
    assert s.volume() == pytest.approx(V0, rel=1e-12), "volume() reports the failed trial's water content"
    assert abs(s.mass_balance_error()) < 1e-12


# ------------------------------------------------------------------------------ strength reduction at failure


@pytest.fixture(scope="module")
def gl_coarse():
    from dike_fem.mechanics_cases import _gl_fos

    return _gl_fos(2.0, 0.02)


def test_strength_reduction_just_below_and_above_the_fos(gl_coarse):
    mech, r = gl_coarse
    assert math.isfinite(r.fos) and 1.25 <= r.fos <= 1.5, r.fos
    assert 0 < r.F_hi - r.F_lo <= 0.02 + 1e-9
    # the bracket is consistent: nothing stood above F_lo, F_hi failed
    assert max(t["F"] for t in r.trials if t["converged"]) == pytest.approx(r.F_lo)
    assert not next(t for t in r.trials if t["F"] == pytest.approx(r.F_hi))["converged"]
    assert all(t["reason"] for t in r.trials if not t["converged"])
    # mech is left at the last stable state (F_lo): solving there again stands at once, with no displacement
    stable = mech.snapshot()
    info = mech.solve(F=r.F_lo, max_it=30)
    assert info.converged and info.iterations <= 2
    assert info.du_max <= 1e-6 * max(r.u0_max, 1e-12) + 1e-12
    # just above the bracket the same trial fails again (same criterion, same start), and a failed trial does not
    # touch the committed state: u, sigma', eps_p stay those of F_lo, all finite
    mech.restore(stable)
    F_above = r.F_hi + 0.01
    info = mech.solve(F=F_above, max_it=30)
    assert not info.converged, f"F = {F_above:.4g} above the FoS bracket stands"
    assert info.reason and all(math.isfinite(x) for x in info.residuals[:1])
    after = mech.snapshot()
    for k in ("u", "sigma", "eps_p"):
        assert np.all(np.isfinite(after[k])), k
        np.testing.assert_array_equal(after[k], stable[k], err_msg=f"a failed trial changed the committed {k}")
    # and just below it (from the stable state at F_lo - 0.01: strengthening) it stands, finite
    mech.restore(stable)
    info = mech.solve(F=r.F_lo - 0.01, max_it=30)
    assert info.converged and math.isfinite(info.du_max)
    ep = mech.plastic_strain_magnitude()
    assert np.all(np.isfinite(ep)) and ep.max() > 0
    assert all(math.isfinite(v) for v in r.mechanism.values())
    mech.restore(stable)


def test_fos_result_is_strict_json(gl_coarse):
    _, r = gl_coarse
    json.dumps(r.to_dict(), allow_nan=False)


# ------------------------------------------------------------------------------ a reversal at every time step


def _vg_hysteresis():
    ret = HysteresisScaling(VanGenuchten(alpha=1.0 / GAMMA_W, n=2.5, S_res=0.05),
                            VanGenuchten(alpha=2.5 / GAMMA_W, n=2.5, S_res=0.05))
    mat = HydraulicMaterial(k_sat=K_SAT, porosity=0.4, retention=ret, name="vg hysteresis")

    def loop(s):
        return ret.wetting.Sr(s), ret.drying.Sr(s)

    return mat, loop


def _surrogate_hysteresis():
    import torch

    from dike_fem.constitutive import SurrogateRetention
    from surrogate.cases import _random_model

    torch.set_num_threads(1)
    ret = SurrogateRetention(_random_model(2, members=3, jitter=0.1), porosity=0.40)
    mat = HydraulicMaterial(k_sat=K_SAT, porosity=0.40, retention=ret, permeability=MualemVanGenuchten(0.55),
                            name="surrogate")
    mdl = ret.model

    def loop(s):
        return (mdl.Sr(s, mdl.initial_state(s.size, "wetting")), mdl.Sr(s, mdl.initial_state(s.size, "drying")))

    return mat, loop


@pytest.mark.parametrize("kind", ["vg", "surrogate"])
def test_hysteresis_reversal_at_every_time_step(kind):
    mat, loop = _vg_hysteresis() if kind == "vg" else _surrogate_hysteresis()
    mesh, ft = _column(n=20)
    dt, n_steps = 60.0, 30
    # the bottom head alternates between -1.3 m and -0.7 m at every step (a suction of 12.7 / 6.9 kPa)
    h_bot = lambda t: -1.0 - 0.3 * (-1.0) ** int(math.floor(t / dt + 0.5))  # noqa: E731
    s = RichardsSolver(mesh, {None: mat}, facet_tags=ft, boundaries=SeepageBoundaries(pressure_head={1: h_bot}),
                       initial=-1.0, options=SeepageOptions(dt_initial=dt, dt_max=dt, dt_min=dt / 64, grow=1.0))
    prev = {"h": s.quadrature_fields()["h"].x.array.copy()}
    stats = {"flips": 0, "steps": 0, "outside": 0.0}

    def check(sol, rec):
        f = _finite_state(sol)
        h, Sr, suc = f["h"].x.array, f["Sr"].x.array, f["suction"].x.array
        st = sol.hysteresis_state()
        dh = h - prev["h"]
        moved = np.abs(dh) > 1e-7
        # the committed direction is the direction of the last increment, wherever the head moved
        assert np.all(st["direction"][moved] == np.sign(dh[moved])), f"step {sol.step_no}: stale direction"
        if "d" in prev:
            both = moved & prev["moved"]
            stats["flips"] += int(np.sum(st["direction"][both] != prev["d"][both]))
        # S_r inside the main loop at every point
        Sw, Sd = loop(suc)
        stats["outside"] = max(stats["outside"], float(np.max(Sw - Sr)), float(np.max(Sr - Sd)))
        assert not np.any(np.isnan(st["s_rev"][st["direction"] != 0])), "NaN reversal suction"
        prev.update(h=h.copy(), d=st["direction"].copy(), moved=moved)
        stats["steps"] += 1

    s.run(n_steps * dt, callback=check)
    assert stats["steps"] == n_steps and not s.failures
    # the points near the bottom reverse at (nearly) every step
    assert stats["flips"] >= 0.9 * (n_steps - 2) * 2, stats
    assert stats["outside"] <= 1e-9, f"S_r outside the main loop by {stats['outside']:.3g}"
    assert abs(s.mass_balance_error()) < 1e-8
