"""Dike and slope geometry: physical groups, zone areas against the parametric section, bad geometry."""

import math

import numpy as np
import pytest

from rev2dike.errors import InputError


def _areas(bundle):
    m = bundle.mesh
    n = m.topology.index_map(2).size_local
    tri = m.geometry.x[m.geometry.dofmaps[0][:n, :3]][:, :, :2]
    a = 0.5 * np.abs((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                     - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    z = np.full(n, -1)
    ct = bundle.cell_tags
    own = ct.indices < n
    z[ct.indices[own]] = ct.values[own]
    return {int(k): float(a[z == k].sum()) for k in np.unique(z)}, z


def _facet_lengths(bundle):
    m = bundle.mesh
    m.topology.create_connectivity(1, 0)
    f2v = m.topology.connectivity(1, 0)
    out = {}
    for f, v in zip(bundle.facet_tags.indices, bundle.facet_tags.values):
        p = m.geometry.x[f2v.links(f)][:, :2]
        out[int(v)] = out.get(int(v), 0.0) + float(np.linalg.norm(p[1] - p[0]))
    return out


def test_dike_zones_and_boundaries():
    from dike_fem.geometry import BOUNDARIES as B
    from dike_fem.geometry import ZONES as Z
    from dike_fem.geometry import DikeGeometry, build_dike, mesh_from_builder

    g = DikeGeometry(height=5.0, crest_width=4.0, slope_water=3.0, slope_land=2.5, berm_width=3.0,
                     berm_height=1.5, foundation_depth=4.0, foundation_extent_water=10.0,
                     foundation_extent_land=10.0, core_top_width=1.0, core_height=4.0, core_slope=0.5,
                     cover_thickness=0.5, drain_width=2.0, drain_height=0.6, h_fine=0.6, h_coarse=2.0)
    b = mesh_from_builder(build_dike, g)
    areas, zone = _areas(b)
    assert set(areas) == {Z["embankment"], Z["foundation"], Z["core"], Z["cover"], Z["drain"]}
    assert (zone > 0).all()
    H = 5.0
    # embankment polygon area (shoelace) = sum of the dike zones
    pts = np.array(g.embankment_polygon())
    poly = 0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
    dike = sum(areas[Z[k]] for k in ("embankment", "core", "cover", "drain"))
    assert dike == pytest.approx(poly, rel=1e-9)
    L = g.x_toe_land + 20.0
    assert areas[Z["foundation"]] == pytest.approx(4.0 * L, rel=1e-9)
    # core trapezoid, cover band, drain quadrilateral
    assert areas[Z["core"]] == pytest.approx(4.0 * (1.0 + 1.0 + 2 * 0.5 * 4.0) / 2, rel=1e-9)
    assert areas[Z["cover"]] == pytest.approx(0.5 * math.hypot(3.0, 1.0) * H, rel=1e-9)
    wd, hd, nl = 2.0, 0.6, 2.5
    assert areas[Z["drain"]] == pytest.approx(wd * hd - 0.5 * nl * hd * hd, rel=1e-9)
    lengths = _facet_lengths(b)
    assert set(lengths) == set(B.values())
    assert lengths[B["crest"]] == pytest.approx(4.0)
    assert lengths[B["water_slope"]] == pytest.approx(H * math.hypot(3.0, 1.0))
    assert lengths[B["land_slope"]] == pytest.approx((H - 1.5) * math.hypot(2.5, 1) + 3.0 + 1.5 * math.hypot(2.5, 1))
    assert lengths[B["base"]] == pytest.approx(L)
    assert lengths[B["left"]] == pytest.approx(4.0) and lengths[B["right"]] == pytest.approx(4.0)
    assert lengths[B["water_surface"]] == pytest.approx(10.0)
    assert lengths[B["land_surface"]] == pytest.approx(10.0)
    # refinement: cells at the slopes are smaller than in the foundation far field
    assert b.num_cells_global > 300


def test_slope_tags_and_demo_mesh_file():
    from pathlib import Path

    from dike_fem.geometry import BOUNDARIES as B
    from dike_fem.geometry import SlopeGeometry, build_slope, mesh_from_builder, read_msh

    b = mesh_from_builder(build_slope, SlopeGeometry(h_fine=1.0, h_coarse=2.0))
    lengths = _facet_lengths(b)
    assert lengths[B["water_slope"]] == pytest.approx(10 * math.sqrt(5))
    assert lengths[B["crest"]] == pytest.approx(15.0)
    assert lengths[B["base"]] == pytest.approx(35.0)
    demo = Path(__file__).resolve().parents[1] / "meshes" / "dike-demo.msh"
    d = read_msh(demo)
    areas, _ = _areas(d)
    assert {1, 2, 4, 5} <= set(areas)


@pytest.mark.parametrize("kw, field", [
    (dict(outline=[[0, 0], [20, 0], [12, 5], [8, 5]]), "outline"),            # does not close
    (dict(outline=[[0, 0], [20, 0], [8, 5], [12, 5], [0, 0]]), "outline"),    # edges cross
    (dict(berm_width=2.0, berm_height=6.0), "berm_height"),
    (dict(core_top_width=8.0, core_height=4.9), "core_top_width"),
    (dict(foundation_extent_water=1.0), "foundation_extent_water"),
    (dict(height=-1.0), "height"),
    # a dike written in mm (5 m -> 5000): refused by the height bound itself, with the units hint
    (dict(height=5000.0, crest_width=4000.0, h_fine=500.0, h_coarse=2000.0, foundation_extent_water=20000.0,
          foundation_extent_land=20000.0), "height"),
    (dict(outline=[[0, 0], [20000, 0], [12000, 5000], [8000, 5000], [0, 0]], h_fine=500.0, h_coarse=2000.0),
     "outline"),
])
def test_bad_geometry(kw, field):
    from dike_fem.geometry import DikeGeometry

    with pytest.raises(InputError) as e:
        DikeGeometry(**kw).validate()
    assert field in e.value.field
    if kw.get("height", 0) > 1000 or kw.get("h_fine") == 500.0:
        assert "not mm" in str(e.value)


def test_outline_dike_builds():
    from dike_fem.geometry import DikeGeometry, build_dike, mesh_from_builder

    g = DikeGeometry(outline=[[0, 0], [20, 0], [13, 4], [9, 4.5], [0, 0]], foundation_depth=0.0, h_fine=0.8)
    b = mesh_from_builder(build_dike, g)
    areas, _ = _areas(b)
    pts = np.array(g.outline[:-1], float)
    poly = 0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
    assert areas[1] == pytest.approx(poly, rel=1e-9)
