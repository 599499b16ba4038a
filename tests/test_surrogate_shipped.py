"""The shipped model (data/model.pt, data/MODEL.md): it loads with its card, cites the shipped dataset, its
recorded held-out metrics are reproduced by evaluate, the physics constraints hold for it on dense grids, and its
strength head obeys its bounds."""

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL, DATA = ROOT / "data" / "model.pt", ROOT / "data" / "rev-ci.h5"
pytestmark = pytest.mark.skipif(not MODEL.exists(), reason="no shipped model")


@pytest.fixture(scope="module")
def shipped():
    from surrogate.api import load

    return load(MODEL, D50=1.4e-4, gamma=0.072)


def test_card_cites_the_shipped_dataset(shipped):
    from rev_sim.dataset import open_dataset

    tr = shipped.card["training"]
    assert tr["dataset"] == "data/rev-ci.h5" and tr["split"] == "case"
    if DATA.exists():
        with open_dataset(DATA) as d:
            assert d.content_hash() == tr["dataset_sha256"]
    assert MODEL.stat().st_size < 2_000_000
    assert shipped.has_strength and shipped.card["strength"]["groups"] >= 2


@pytest.mark.skipif(not DATA.exists(), reason="no shipped dataset")
def test_evaluate_reproduces_the_card(shipped):
    from surrogate.evaluate import evaluate_cases, held_out_cases

    held, _ = held_out_cases(shipped, DATA)
    assert sorted(c.id for c in held) == sorted(shipped.card["training"]["cases_test"])
    met = evaluate_cases(shipped, held)["metrics"]
    for k, v in shipped.card["metrics"].items():
        if k.endswith("_rmse"):
            assert met[k] == pytest.approx(v, rel=1e-9), k
    ev = json.loads((ROOT / "data" / "model.eval.json").read_text())
    assert ev["metrics"]["surrogate_Sr_rmse"]["value"] == pytest.approx(met["surrogate_Sr_rmse"], rel=1e-9)


def test_shipped_model_physics_on_dense_grids(shipped):
    m = shipped
    s = np.geomspace(1.0, 3e4, 3000)
    mk = lambda n, b: m.initial_state(n, b, 0.67, 25.0, 47.0)  # noqa: E731
    Sd, Sw = m.Sr(s, mk(s.size, "drying")), m.Sr(s, mk(s.size, "wetting"))
    assert np.all(np.diff(Sd) <= 1e-12) and np.all(np.diff(Sw) <= 1e-12) and np.all(Sw <= Sd + 1e-12)
    assert np.all(-m.dSr_ds(s, mk(s.size, "drying")) > 0)
    Sg = np.linspace(0.0, 1.0, 1001)
    out = m.evaluate(Sg, 0.67, mk(Sg.size, "drying"))
    assert out["p_cap"][0] == 0 and out["p_cap"][-1] == 0 and np.all((out["chi"] >= 0) & (out["chi"] <= 1))
    c, phi = m.strength(Sg, 0.4426, mk(Sg.size, "drying"))
    assert np.all(c >= 0) and c[0] == 0 and c[-1] == 0 and np.all((phi >= 10) & (phi <= 60))


DEM_MODEL, DEM_DATA = ROOT / "data" / "model-dem.pt", ROOT / "data" / "rev-dem.h5"


@pytest.mark.skipif(not (DEM_MODEL.exists() and DEM_DATA.exists()), reason="no dense-REV model/dataset")
def test_dense_rev_model_reproduces_its_card_and_beats_every_baseline():
    # data/model-dem.pt, trained on data/rev-dem.h5 (27-grain periodic DEM packings, a falling SWCC): its card
    # cites the dataset, evaluate reproduces the card's held-out metrics, and on them the surrogate beats van
    # Genuchten, the Kool-Parker scaling and chi = S_r on every target (data/MODEL.md, "Dense-REV model")
    from rev_sim.dataset import open_dataset
    from surrogate.api import load
    from surrogate.evaluate import evaluate_cases, held_out_cases

    m = load(DEM_MODEL, D50=1.4e-4, gamma=0.072)
    tr = m.card["training"]
    assert tr["dataset"] == "data/rev-dem.h5"
    with open_dataset(DEM_DATA) as d:
        assert d.content_hash() == tr["dataset_sha256"]
    held, _ = held_out_cases(m, DEM_DATA)
    met = evaluate_cases(m, held)["metrics"]
    for k, v in m.card["metrics"].items():
        if k.endswith("_rmse"):
            assert met[k] == pytest.approx(v, rel=1e-9), k
    for t in ("Sr", "suction", "p_cap"):
        for b in ("vg", "scaling"):
            assert met[f"surrogate_{t}_rmse"] < met[f"baseline_{b}_{t}_rmse"], (t, b, met)
    assert met["surrogate_chi_rmse"] < met["baseline_bishop_chi_rmse"]
