"""examples/03_train_surrogate.sh at reduced size (few epochs, one member): train on a dataset with hydraulic and
triaxial records, evaluate against the baselines, write the card; the outputs exist and are consistent."""

import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from fixtures_hysteresis import write_fixture_dataset  # noqa: E402
from test_surrogate_strength import write_triaxial_fixture  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CI_HASH = "65246cb9fed92a318918313d986b89c8a9279b1abd04bcc683046ed27409267b"  # data/rev-ci.h5 (data/README.md)


def _dataset(tmp: Path) -> Path:
    """The shipped CI dataset when it is there (copied, with the strength fixture's triaxial records added),
    else the synthetic hydraulic fixture; triaxial records from the strength fixture in both cases."""
    from rev_sim.dataset import DatasetWriter, open_dataset

    tx = write_triaxial_fixture(tmp / "tx.h5", S_values=(0.0, 0.2, 0.5), sigma3=(1e4, 3e4),
                                samples=(("dense", 0.38),))
    ci = ROOT / "data" / "rev-ci.h5"
    ds = tmp / "ds.h5"
    if ci.exists():
        ds.write_bytes(ci.read_bytes())
    else:
        write_fixture_dataset(ds, n_cases=6, seed=3)
    with open_dataset(tx) as src, DatasetWriter(ds) as w:
        for cid in src.case_ids(record_type="triaxial"):
            if not w.has_case(cid):
                w.write_case(cid, src.read_case(cid))
    return ds


def test_example_script_reduced(tmp_path):
    ds = _dataset(tmp_path)
    out = tmp_path / "s" / "model.pt"
    env = dict(os.environ, DATASET=str(ds), OUT=str(out), EPOCHS="25", PATIENCE="25", MEMBERS="1",
               REPORT=str(tmp_path / "report"), EXTRA="--strength-epochs 60",
               REV2DIKE=str(ROOT / ".venv" / "bin" / "rev2dike"))
    r = subprocess.run(["bash", str(ROOT / "examples" / "03_train_surrogate.sh")], env=env, cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    card = json.loads(out.with_name("model.card.json").read_text())
    ev = json.loads(out.with_name("model.eval.json").read_text())
    assert ev["case"] == "surrogate-evaluate"
    assert {"surrogate_Sr_rmse", "baseline_vg_Sr_rmse", "baseline_scaling_suction_rmse"} <= set(ev["metrics"])
    assert card["training"]["split"] in ("case", "segment") and card["training"]["cleaning"]["points"] > 0
    assert card["strength"]["groups"] == 3 and card["strength"]["weights_sha256"]
    for name in ("model.loss.png", "model.parity.png", "model.loops.png", "model.strength.png", "model.report.json"):
        assert (tmp_path / "report" / name).stat().st_size > 100, name
    assert "strength head" in r.stdout
    if card["training"]["dataset_sha256"] == CI_HASH:
        # the stated error of this reduced run on the CI dataset (1 member, 25 epochs; measured S_r 0.319,
        # suction 8.73, p* 1.85, chi 0.218 on the 2-core CPU on the dataset 9ee9b403; the thresholds also hold on
        # the final 65246cb9): p* and chi beat their baselines already
        m = {k: v["value"] for k, v in ev["metrics"].items()}
        assert m["surrogate_Sr_rmse"] < 0.5 and m["surrogate_p_cap_rmse"] < 2.5 and m["surrogate_chi_rmse"] < 0.25, m
        assert m["surrogate_p_cap_rmse"] < min(m["baseline_vg_p_cap_rmse"], m["baseline_scaling_p_cap_rmse"]), m
        assert m["surrogate_chi_rmse"] < m["baseline_bishop_chi_rmse"], m
