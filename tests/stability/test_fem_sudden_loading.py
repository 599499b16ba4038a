"""Hard case (issue #23, item 2): the outer water raised at once to 4.9 m against a dry, hysteretic dike.

The asymmetric 7 m dike (water side 1:3, land side 1:2, crest 4 m, 3 m foundation) at h_fine = 0.3 (1432 cells),
water table at the foundation's base (y = -3 m), suction cap 1 MPa, a sand with Kool-Parker hysteresis; read from
a dike file (spec -> mesh -> the analysis' seepage solver), the seepage alone (no mechanics).

Mechanism (docs/seepage.md, "Sudden loading"): the first accepted step moves the dry points next to the flooded
slope by metres along the wetting direction while it iterated on the *drying* branch of the accepted state; the
commit then records the reversal at the step's start and the wetting scanning curve holds half the water at the
accepted head (W 0.00375 -> 0.00189 at x = (9.43, 2.87)). The next step must give that water back at once: its
iterates flip between h = -5 m and h = +2.8 m (W 0.001 <-> 0.38) at every dt down to dt_min, so the run stopped at
step 2. The fix: the iterates use the scanning curve their commit gives (``SeepageOptions.hysteresis_in_step``).
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import dike_fem._dolfinx  # noqa: F401
from mpi4py import MPI

from rev2dike.errors import InstabilityError

DIKE = """
name = "sudden-loading"
[geometry]
height = 7.0
crest_width = 4.0
slope_water = 3.0
slope_land = 2.0
foundation_depth = 3.0
foundation_extent_water = 8.0
foundation_extent_land = 8.0
h_fine = 0.3
h_coarse = 2.0
[materials.embankment]
E = 2.0e7
nu = 0.3
c = 4.0e3
phi = 30.0
gamma_dry = 16.5e3
porosity = 0.38
k_sat = 2.0e-5
vg_alpha = 3.0e-4
vg_n = 3.0
vg_alpha_wetting = 6.0e-4
[materials.foundation]
E = 3.0e7
nu = 0.3
c = 10.0e3
phi = 28.0
gamma_dry = 17.0e3
porosity = 0.40
k_sat = 2.0e-6
vg_alpha = 1.0e-4
vg_n = 1.8
[initial]
water_table = -3.0
s_max = 1.0e6
[scenario]
t_end = 60.0
[scenario.water_level]
type = "constant"
z = 4.9
[seepage]
dt_initial = 60.0
[stability]
times = [0.0, 60.0]
"""


def _solver(tmp_path, **seepage):
    from dike_fem.analysis import _scenario, seepage_solver
    from dike_fem.geometry import build_dike, mesh_from_builder
    from dike_fem.spec import load

    p = tmp_path / "d.toml"
    extra = "".join(f"{k} = {str(v).lower() if isinstance(v, bool) else v}\n" for k, v in seepage.items())
    p.write_text(textwrap.dedent(DIKE).replace("[seepage]\n", "[seepage]\n" + extra))
    spec = load(p)
    sc = _scenario(spec)
    b = mesh_from_builder(build_dike, spec.geometry, MPI.COMM_WORLD)
    s, _ = seepage_solver(spec, b, sc, spec.geometry.crest_level)
    return s, b


def test_sudden_loading_of_a_dry_hysteretic_dike_runs(tmp_path):
    # measured (2-core CPU, shared): 17 steps, 11 failed attempts, 4 dt cuts, 107 Newton iterations, 7 s
    s, b = _solver(tmp_path)
    assert b.num_cells_global > 1200
    s.run()
    assert s.t == pytest.approx(60.0)
    assert np.all(np.isfinite(s.h.x.array))
    assert abs(s.mass_balance_error()) < 1e-6
    assert s.cumulative_inflow["outer water"] > 0
    # committing the last step left W at the accepted head unchanged (the cause of the old failure)
    vm = s.qm.points.evaluate(s.qm.head())
    np.testing.assert_allclose(vm.W[s.qm.expand], s.W_n.x.array[s.qm.dofs], rtol=0, atol=1e-12)


def test_sudden_loading_failed_with_the_accepted_branch(tmp_path):
    # the reproducer: the old iteration on the accepted state's branch stops at step 2 (t = 3.75 s) with dt cut to
    # below dt_min at a dry point beside the flooded slope
    s, _ = _solver(tmp_path, hysteresis_in_step=False)
    with pytest.raises(InstabilityError) as e:
        s.run()
    assert e.value.step == 2 and "dt_min" in str(e.value)
