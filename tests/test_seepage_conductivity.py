"""The conductivity at the quadrature points (issue #8, ``SeepageOptions.conductivity``): the exponential divided
differences behind "loglinear", the vertex -> Gauss map of "interpolated", exact Newton Jacobians (finite
differences) and the accuracy of each option on Tracy's analytic column (docs/seepage.md, "Conductivity")."""

import importlib.util
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dike_fem.seepage import SeepageOptions, exp_divided_difference
from dike_fem.seepage_cases import tracy_column, tracy_errors
from rev2dike.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def test_exp_divided_difference_closed_forms():
    # two nodes: the logarithmic mean (e^b - e^a) / (b - a); coincident nodes: e^x / k!
    a = np.array([-30.0, -5.0, 0.0, 2.0, -700.0])
    b = np.array([-1.0, -5.0 + 1e-9, 1e-14, 2.0, 0.0])
    ref = np.where(np.abs(b - a) > 1e-6, (np.exp(b) - np.exp(a)) / np.where(b != a, b - a, 1.0),
                   np.exp(0.5 * (a + b)))
    np.testing.assert_allclose(exp_divided_difference(np.stack([a, b], axis=1)), ref, rtol=1e-12)
    for k in range(1, 5):
        x = np.full((1, k + 1), -3.0)
        assert exp_divided_difference(x)[0] == pytest.approx(math.exp(-3.0) / math.factorial(k), rel=1e-14)
    # order of the nodes does not matter; a spread of 600 neither overflows nor underflows to nonsense
    x = np.array([[0.0, -600.0, -300.0], [-300.0, 0.0, -600.0]])
    v = exp_divided_difference(x)
    assert v[0] == pytest.approx(v[1], rel=1e-14) and v[0] == pytest.approx(1.0 / (600.0 * 300.0), rel=1e-10)


def test_exp_divided_difference_is_the_mean_over_a_triangle():
    # Hermite-Genocchi: mean of exp(l) over a triangle, l linear with vertex values x = 2! exp[x0, x1, x2];
    # reference by a fine midpoint rule on the reference triangle
    m = 400
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    keep = i + j < m - 1
    s, t = (i[keep] + 1 / 3) / m, (j[keep] + 1 / 3) / m    # lower sub-triangles' centroids
    s2, t2 = (i[keep] + 2 / 3) / m, (j[keep] + 2 / 3) / m  # upper ones
    s = np.concatenate([s, s2, (i[i + j == m - 1] + 1 / 3) / m])
    t = np.concatenate([t, t2, (j[i + j == m - 1] + 1 / 3) / m])
    for x in ([-1.0, 0.5, 2.0], [-10.0, -10.0 + 1e-8, 0.0], [-3.0, -3.0, -3.0], [0.0, -0.3, 0.2]):
        ell = x[0] * (1 - s - t) + x[1] * s + x[2] * t
        ref = np.exp(ell).mean()
        assert 2.0 * exp_divided_difference(np.array([x]))[0] == pytest.approx(ref, rel=2e-5), x


def test_vertex_values_are_interpolated_in_the_dofmap_order():
    # a linear field sampled at the vertex points and mapped by the P1 shape functions must equal the field at
    # the Gauss points (checks basix's vertex numbering against the dofmap on a triangle mesh, both storages)
    for lumped in (True, False):
        s, _ = tracy_column(6, dim=2, nx=3, options=dict(conductivity="interpolated", mass_lumping=lumped))
        s.h.interpolate(lambda x: 1.0 + 2.0 * x[0] - 3.0 * x[1])
        np.testing.assert_allclose(s.to_gauss(s.qk.head()), s.qs.head(), atol=1e-13)


@pytest.mark.parametrize("dim", [1, 2])
@pytest.mark.parametrize("conductivity", ["gauss", "interpolated", "loglinear"])
def test_newton_jacobian_is_exact(conductivity, dim):
    # the assembled Jacobian against central differences of the residual on a rough head field (wet and dry)
    import dolfinx

    rng = np.random.default_rng(3)
    s, _ = tracy_column(5, dim=dim, nx=2, options=dict(conductivity=conductivity))
    h = -4.0 * rng.uniform(size=s.h.x.array.size) ** 2
    h[:3] = 0.2
    s.h.x.array[:] = h
    s.idt.value = 1e-3

    def residual():
        s._evaluate()
        return -dolfinx.fem.assemble_vector(s.L_form).array.copy()

    s._evaluate()
    A = dolfinx.fem.assemble_matrix(s.J_form).to_dense()
    eps, J = 1e-7, np.zeros_like(A)
    for j in range(h.size):
        s.h.x.array[j] = h[j] + eps
        rp = residual()
        s.h.x.array[j] = h[j] - eps
        J[:, j] = (rp - residual()) / (2 * eps)
        s.h.x.array[j] = h[j]
    assert np.abs(J - A).max() <= 1e-6 * np.abs(J).max()


def test_tracy_accuracy_and_order_of_each_conductivity():
    # measured (2-core CPU, docs/seepage.md): theta L2 at N = 25/50/100 -- gauss 1.11e-2/4.02e-3/1.39e-3,
    # loglinear 7.2e-3/2.5e-3/8.7e-4 (both order ~1.5), interpolated 2.96e-2/1.42e-2/6.7e-3 (order ~1.1: on P1
    # simplices it is exactly the arithmetic cell mean of the nodal K, which overestimates the flux in the dry
    # boundary layer)
    err = {}
    for c in ("gauss", "interpolated", "loglinear"):
        e = []
        for n in (25, 50, 100):
            s, p = tracy_column(n, dt_max=2.0 * 2000.0 / n, options=dict(conductivity=c))
            s.run(2.0e4)
            assert abs(s.mass_balance_error()) < 1e-9
            e.append(tracy_errors(s, p)["theta_l2"])
        err[c] = np.array(e)
    order = {c: float(np.polyfit(np.log([1 / 25, 1 / 50, 1 / 100]), np.log(e), 1)[0]) for c, e in err.items()}
    assert order["loglinear"] > 1.35 and order["gauss"] > 1.35, order
    assert np.all(err["loglinear"] < err["gauss"]), err
    assert err["loglinear"][1] < 6e-3 and err["gauss"][1] < 6e-3           # the bound of test_seepage_tracy
    assert err["interpolated"][1] > 6e-3 and order["interpolated"] < 1.3, (err, order)


def test_default_and_bad_conductivity():
    assert SeepageOptions().conductivity == "loglinear"
    with pytest.raises(InputError) as e:
        SeepageOptions(conductivity="harmonic").validate()
    assert e.value.field == "seepage.conductivity"
    # the dike file: [seepage] conductivity is checked before any compute
    spec = importlib.util.spec_from_file_location("_dike_input", ROOT / "tests" / "test_dike_input.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from dike_fem.spec import parse
    import tomllib

    raw = tomllib.loads(textwrap.dedent(mod.BASE))
    raw["seepage"] = {"conductivity": "gauss"}
    assert parse(raw).seepage["conductivity"] == "gauss"
    raw["seepage"] = {"conductivity": "upwind"}
    with pytest.raises(InputError) as e:
        parse(raw)
    assert e.value.field == "seepage.conductivity"
