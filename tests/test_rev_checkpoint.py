"""Per-state checkpoints of a REV case (issue #18): a run interrupted after any recorded state and resumed from its
checkpoint gives the same states, bit for bit (cpu), as the uninterrupted run; the campaign runner continues a case
from its checkpoint and deletes it once the case is recorded."""

from __future__ import annotations

import numpy as np
import pytest

from rev_sim.scene import parse_scene

SCENE = """
[scene]
name = "pair-cycle"
[domain]
kind = "box"
size = [2.4e-3, 2.0e-3, 2.0e-3]
dx = 1.0e-4
[materials.glass]
density = 2500
[grains]
centres = [[0.7e-3, 1.0e-3, 1.0e-3], [1.7e-3, 1.0e-3, 1.0e-3]]
radii = [4.5e-4, 4.5e-4]
[fluid]
nu_l = 1e-5
nu_g = 1e-4
[wetting]
theta_drying = 30
theta_wetting = 45
[lbm]
W = 4.0
gamma_lu = 0.05
rho_ref = 1000.0
check_every = 20
relax_steps = 80
[initial]
kind = "bridges"
gap_max = 3e-4
droplet_radius = 2.5e-4
[[process]]
kind = "equilibrate"
steps = 60
[[process]]
kind = "cycle"
start = "wetting"
reversals = [0.04, 0.015, 0.03]
increment_S_r = 0.01
"""

FIELDS = ("S_r", "suction", "p_cap", "chi", "direction", "water_volume", "umax_lu", "suction_change", "at_rest",
          "steps")


class _Stop(Exception):
    pass


def _run(tmp_path, name, stop_after=None, resume=False):
    from rev_sim.engine import REVEngine

    eng = REVEngine(parse_scene(SCENE), device="cpu", checkpoint=tmp_path / f"{name}.npz", duriez_wan=False)
    if stop_after is not None:   # a kill after the k-th recorded state (its checkpoint is written)
        orig = eng._save_checkpoint

        def save(states, cursor):
            orig(states, cursor)
            if len(states) == stop_after:
                raise _Stop

        eng._save_checkpoint = save
    return eng, eng.run(resume=resume)


@pytest.mark.parametrize("stop_after", [1, 4])
def test_resume_from_a_checkpoint_is_bit_identical(tmp_path, stop_after):
    _, full = _run(tmp_path, "full")
    assert len(full.states) >= 6 and {s.direction for s in full.states} == {-1, 1}
    with pytest.raises(_Stop):
        _run(tmp_path, "cut", stop_after=stop_after)
    eng, res = _run(tmp_path, "cut", resume=True)
    assert len(res.states) == len(full.states)
    for a, b in zip(full.states, res.states):
        for k in FIELDS:
            assert getattr(a, k) == getattr(b, k), (k, getattr(a, k), getattr(b, k))
        assert np.array_equal(a.forces, b.forces) and np.array_equal(a.sigma_cap, b.sigma_cap)


def test_checkpoint_of_another_scene_is_refused(tmp_path):
    from rev2dike.errors import InputError
    from rev_sim.engine import REVEngine

    with pytest.raises(_Stop):
        _run(tmp_path, "x", stop_after=1)
    eng = REVEngine(parse_scene(SCENE.replace("theta_wetting = 45", "theta_wetting = 50")), device="cpu",
                    checkpoint=tmp_path / "x.npz", duriez_wan=False)
    with pytest.raises(InputError, match="checkpoint"):
        eng.run(resume=True)


def test_campaign_case_continues_from_its_checkpoint_and_deletes_it(tmp_path):
    from rev_sim.campaign import run_case

    with pytest.raises(_Stop):
        _run(tmp_path, "case", stop_after=3)
    ck = tmp_path / "case.npz"
    assert ck.exists()
    rec = run_case("pair-cycle", SCENE, device="cpu", checkpoint=str(ck))
    _, full = _run(tmp_path, "ref")
    assert rec.status == "ok" and len(rec) == len(full.states)
    assert np.array_equal(rec.suction, np.array([s.suction for s in full.states]))
    assert not ck.exists()
