"""The generated (unrolled) Warp kernels against the readable numpy reference, and the code generator itself."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rev_sim.lbm import codegen, geometry, init, reference
from rev_sim.units import LatticeParams


def _setup(phase, visc_mode="nu_linear"):
    from rev_sim.lbm.solver import PhaseFieldLBM

    shape = (14, 12, 16)
    prm = LatticeParams(gamma=0.02, W=3.0, rho_l=1.0, rho_g=0.01, nu_l=0.05, nu_g=0.2, M=0.08,
                        gravity=(1e-5, 0.0, -2e-5), phase_lattice=phase, visc_mode=visc_mode)
    st = geometry.plane(shape, 2, 2, sid=0)
    sim = PhaseFieldLBM(shape, prm, device="cpu", centres=[[4.3, 6.2, 9.1]], radii=[2.6], static_solid=st,
                        theta_deg=[50.0, 120.0])
    phi = init.droplet(shape, (9.0, 6.0, 5.0), 3.5, prm.W, periodic=(True, True, False))
    rng = np.random.default_rng(1)
    u0 = (1e-3 * rng.standard_normal(shape + (3,))).astype(np.float32)
    sim.set_phi(phi, p0=1e-3 * phi, u0=u0)
    return sim, prm


@pytest.mark.parametrize("phase,visc", [("D3Q7", "nu_linear"), ("D3Q19", "mu_linear")])
def test_generated_kernels_match_numpy_reference(phase, visc):
    sim, prm = _setup(phase, visc)
    solid = sim.solid.numpy()
    centres = sim.centres.numpy().astype(np.float64)
    nodes, normals, hs = reference.boundary_nodes(solid, centres, sim.n_grains)   # h = 1/2 (default)
    assert sim.n_boundary == len(nodes)
    # the solver's boundary list (built by a kernel, unordered) matches the reference one
    nb = sim.n_boundary
    got = {tuple(n): (v, h) for n, v, h in zip(sim._bnodes.numpy()[:nb], sim._bnormals.numpy()[:nb],
                                               sim._bh.numpy()[:nb])}
    for n, v, h in zip(nodes, normals, hs):
        np.testing.assert_allclose(got[tuple(n)][0], v, atol=1e-5)
        assert got[tuple(n)][1] == pytest.approx(h, abs=1e-5)
    cos_t = np.cos(np.radians(sim.theta_deg))
    st = {"f": sim.f.numpy().astype(np.float64), "g": sim.g.numpy().astype(np.float64),
          "phi": sim.phi.numpy().astype(np.float64), "phiu": sim.phiu.numpy().astype(np.float64)}
    st["phiu"] = np.moveaxis(st["phiu"], -1, 0)
    fl = solid < 0
    for _ in range(3):
        st = reference.step(st, prm, solid, nodes, normals, cos_t, hs)
        sim.step(1)
    a = sim.numpy()
    np.testing.assert_allclose(a["phi"][fl], st["phi"][fl], atol=2e-6)
    bnd = tuple(nodes.T)
    np.testing.assert_allclose(a["phi"][bnd], st["phi"][bnd], atol=2e-6)  # wetting values on solid nodes
    np.testing.assert_allclose(a["p"][fl], st["p"][fl], atol=2e-6)
    np.testing.assert_allclose(np.moveaxis(a["u"], -1, 0)[:, fl], st["u"][:, fl], atol=2e-7)
    np.testing.assert_allclose(sim.f.numpy()[:, fl], st["f"][:, fl], atol=2e-6)
    np.testing.assert_allclose(sim.g.numpy()[:, fl], st["g"][:, fl], atol=2e-6)
    # and something actually happened (the comparison is not between two untouched states)
    assert np.abs(st["u"][:, fl]).max() > 1e-4


def test_generated_source_is_straight_line():
    for phase in ("D3Q7", "D3Q19"):
        src = codegen.gen_source(phase)
        hydro = src.split("def hydro_step")[1].split("@wp.kernel")[0]
        assert not re.search(r"^\s*for\s", hydro, re.M), "hydro_step must have no loops"
        assert not re.search(r"^\s*for\s", src.split("def phase_stream")[1].split("@wp.kernel")[0], re.M)
        # every direction spelled out once in the collision: f_out[q, ...] for q = 0..18, g_out for 0..Q-1
        for q in range(19):
            assert f"f_out[{q}, i, j, k]" in hydro
        Qg = 7 if phase == "D3Q7" else 19
        assert hydro.count("g_out[") == Qg


def test_compiled_cpu_code_has_no_runtime_direction_loop():
    """Warp's generated C++ of hydro_step (CPU): straight-line, no loop labels over a local population array."""
    from warp._src.context import ModuleBuilder

    mod = codegen.kernels("D3Q7")
    m = mod.hydro_step.module
    cpp = ModuleBuilder(m, m.options).codegen("cpu")
    start = re.search(r"static void hydro_step_\w+_cpu_kernel_forward\(", cpp)
    assert start is not None
    body = cpp[start.end():]
    body = body[:re.search(r"\n(static|WP_API) ", body).start()]
    assert len(body) > 5000  # the whole kernel body
    assert "goto" not in body and "for_start" not in body
    assert "vec_t<19" not in body and "vec_t<7" not in body


def test_traffic_counts():
    # f in/out, g read twice (phase_stream, hydro) + written, phi w+r, solid twice, p, u, rho, phiu r+w
    assert codegen.bytes_per_node("D3Q7") == 4 * (19 * 2 + 7 * 3 + 2 + 2 + 1 + 3 + 1 + 6)
    assert codegen.bytes_per_node("D3Q19") > codegen.bytes_per_node("D3Q7")


def test_traffic_floors_of_the_aa_step():
    """The byte counts the bench divides by (issue #20): the AA pair as implemented (280 B D3Q7, 424 B D3Q19 in
    float32; 168 / 240 B in float16) and the fused floors (f and g read and written once plus the solid flag)."""
    for phase, impl, impl16 in (("D3Q7", 280, 168), ("D3Q19", 424, 240)):
        Qg = 7 if phase == "D3Q7" else 19
        fl = codegen.traffic_floors(phase)
        assert fl["implemented"] == codegen.bytes_per_node(phase, "aa") == impl
        assert codegen.traffic_floors(phase, "float16")["implemented"] == impl16
        assert fl["fused"] == 2 * 4 * (19 + Qg) + 4 and fl["fused_float16"] == 2 * 2 * (19 + Qg) + 4
        assert fl["populations_once"] < fl["fused_float16"] < fl["fused"] < fl["implemented"]


def test_bench_lbm_reports_the_memcpy_bound(tmp_path):
    """``bench lbm`` on the CPU: the memcpy bound measured in the same run and the fraction against it."""
    from rev2dike.contract import run_case
    from rev2dike.registry import cases_of

    res = run_case(cases_of("bench")["lbm"], "ci", "cpu", tmp_path, {"steps": 2})
    m = {k: x.value for k, x in res.metrics.items()}
    assert res.passed and m["memcpy_GB_s"] > 0
    assert abs(m["fraction_of_memcpy"] - m["effective_GB_s"] / m["memcpy_GB_s"]) < 1e-9
    assert m["bytes_floor_fused"] == codegen.traffic_floors("D3Q7")["fused"]
    assert m["MLUPS_at_memcpy_fused"] > m["MLUPS_at_memcpy_implemented"]


def test_geometric_wetting_distance_list():
    """The experimental geometric h (wetting_h=None) of the boundary list: r - |x - c| clamped to [0.25, 1.5]."""
    from rev_sim.lbm.solver import PhaseFieldLBM

    shape = (14, 12, 16)
    sim = PhaseFieldLBM(shape, LatticeParams(gamma=0.01, W=3.0), device="cpu", centres=[[6.3, 6.2, 8.1]],
                        radii=[3.6], theta_deg=60.0, wetting_h=None)
    nodes, normals, hs = reference.boundary_nodes(sim.solid.numpy(), sim.centres.numpy().astype(float), 1,
                                                  sim.radii.numpy().astype(float))
    nb = sim.n_boundary
    got = {tuple(n): h for n, h in zip(sim._bnodes.numpy()[:nb], sim._bh.numpy()[:nb])}
    assert nb == len(nodes) and hs.min() >= 0.25 and hs.max() <= 1.5 and np.ptp(hs) > 0.3
    for n, h in zip(nodes, hs):
        assert got[tuple(n)] == pytest.approx(h, abs=1e-5)
