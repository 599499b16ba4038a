"""Accuracy cost of float16 population storage (issue #10): the same LBM cases with f and g stored as float32,
float16 (the shipped encoding: f_q / w_q, g_q / w_q, g_0 as a high + low pair) and the other encodings.

    python bench/lbm_float16.py --device cpu --json results/bench/lbm_float16_cpu.json --record

For each storage (``--storages``, default ``float32,float16,float16-plain``; ``float16-centred`` is the
g_q / w_q - 1/2 encoding) it runs, at CI size:

* ``validate laplace`` (Delta p of R = 7 and 9 lu droplets against 2 gamma / R, the spurious velocity, gamma from
  the slope),
* ``validate contact-angle-flat`` and ``contact-angle-sphere`` at 30, 90 and 150 deg (``--angles``),
* one doublet (``rev_sim.lbm.capillary_cases.doublet_run``: R = 10 lu, D = 0.25 R, V = 10 uL scaled to R = 4 mm,
  theta = 20 deg; axial force F / (gamma R) against the Young-Laplace bridge of the measured bridge volume),
* water-volume conservation: a droplet sitting on a grain (32^3, 60 deg, gravity 1e-7 lu), ``--volume-steps``
  steps (3,000), max |V(t) - V(0)| / V(0) over samples every 250 steps, and at the end max |phi - phi_float32|,
  max |u - u_float32| / u_max in the water and in the air, max |p - p_float32| / max |p|; with gamma = 0.01 lu and
  again with gamma = 1e-4 lu (slow flow: u_max ~ 7e-5 lu).

The storage reaches the validation cases through ``REV2DIKE_LBM_STORAGE`` (read by
:class:`rev_sim.lbm.solver.PhaseFieldLBM` when its params keep the default). ``--json`` writes every metric;
``--record`` writes the table of the "float16 storage" section of docs/benchmarks.md (between its markers,
bench/docsection.py). Speed (MLUPS, fraction of the copy bound) is ``bench/lbm_bench.py --storage`` on the GPU
(``bench/gpu_session.sh float16``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- float16-table:begin -->", "<!-- float16-table:end -->"


def volume_run(storage: str, device: str, steps: int, n: int = 32, gamma: float = 0.01) -> dict:
    """A droplet on a grain (weak gravity along -z), ``steps`` steps: water-volume drift, u_max and the final
    phi, u, p (compared with the baseline's in :func:`main`)."""
    from rev_sim.lbm import init
    from rev_sim.lbm.solver import PhaseFieldLBM
    from rev_sim.units import LatticeParams

    prm = LatticeParams(gamma=gamma, W=4.0, storage=storage, gravity=(0.0, 0.0, -1e-7))
    c = n / 2
    sim = PhaseFieldLBM((n, n, n), prm, device=device, centres=[[c, c, c - 7]], radii=[6.0], theta_deg=60.0)
    sim.set_phi(init.droplet((n, n, n), (c, c, c + 1), 7.0, prm.W))
    v0 = sim.water_volume()
    drift, done = 0.0, 0
    t0 = time.perf_counter()
    while done < steps:
        k = min(250, steps - done)
        sim.step(k)
        done += k
        d = sim.check_stability()
        drift = max(drift, abs(d["water_volume"] - v0) / v0)
    return {"volume_drift_max": drift, "volume_umax": d["umax"], "volume_steps": steps, "gamma": gamma,
            "volume_wall_s": time.perf_counter() - t0, "phi": sim.phi.numpy(), "solid": sim.solid.numpy(),
            "u": sim.u.numpy(), "p": sim.p.numpy()}


def doublet_small(device: str) -> dict:
    from rev_sim.lbm.capillary_cases import DOUBLET, THETA_DOUBLET, doublet_run

    cfg = dict(DOUBLET["ci"])
    R = 10.0
    cfg.update(R=R, max_steps=3000, min_steps=1000)
    V = 10e-9 / 4e-3 ** 3 * R ** 3          # 10 uL at R = 4 mm, in lu^3
    r = doublet_run(R, 0.25 * R, V, THETA_DOUBLET, cfg, device=device)
    return {"doublet_F": r["F_delta_L0"], "doublet_F_yl": r["F_yl"], "doublet_steps": r["steps"],
            "doublet_V": r["V"], "doublet_wall_s": r["wall_s"]}


def run_storage(storage: str, device: str, angles: str, volume_steps: int, out_dir: Path) -> dict:
    from rev2dike.contract import run_case
    from rev2dike.registry import cases_of

    os.environ["REV2DIKE_LBM_STORAGE"] = storage
    val = cases_of("validate")
    res: dict = {"storage": storage}
    for name, opts in (("laplace", {}), ("contact-angle-flat", {"angles": angles}),
                       ("contact-angle-sphere", {"angles": angles})):
        r = run_case(val[name], "ci", device, out_dir / storage / name, opts)
        res[name] = {"passed": r.passed, "wall_s": r.wall_s, "error": r.error,
                     "metrics": {k: {"value": m.value, "reference": m.reference} for k, m in r.metrics.items()}}
        print(f"  {storage} {name}: {'pass' if r.passed else 'FAIL'} {r.wall_s:.0f} s", flush=True)
    res["doublet"] = doublet_small(device)
    print(f"  {storage} doublet: F = {res['doublet']['doublet_F']:.4g} (YL {res['doublet']['doublet_F_yl']:.4g})",
          flush=True)
    res["volume"] = volume_run(storage, device, volume_steps)
    res["volume_low_gamma"] = volume_run(storage, device, volume_steps, gamma=1e-4)
    print(f"  {storage} volume: drift {res['volume']['volume_drift_max']:.2e}, "
          f"{res['volume_low_gamma']['volume_drift_max']:.2e} (gamma 1e-4)", flush=True)
    os.environ.pop("REV2DIKE_LBM_STORAGE", None)
    return res


def table(runs: list[dict], device_label: str, command: str) -> str:
    import numpy as np

    names = [r["storage"] for r in runs]

    def metric(r, case, key):
        m = r[case]["metrics"].get(key)
        return (m["value"], m["reference"]) if m else (math.nan, None)

    rows = []

    def add(label, ref, vals, fmt="{:.4g}"):
        rows.append(f"| {label} | {ref} | " + " | ".join(fmt.format(v) if np.isfinite(v) else "-" for v in vals) + " |")

    for key, lab in (("dp_R7", "Laplace Delta p, R = 7 lu (lu)"), ("dp_R9", "Laplace Delta p, R = 9 lu (lu)")):
        ref = metric(runs[0], "laplace", key)[1]
        add(lab, f"{ref:.4g}" if ref else "-", [metric(r, "laplace", key)[0] for r in runs])
    add("gamma from the Delta p slope (lu)", "0.01", [metric(r, "laplace", "gamma_from_slope")[0] for r in runs])
    for key, lab in (("u_spurious_R7", "spurious velocity, R = 7 (lu)"), ("u_spurious_R9", "spurious velocity, R = 9 (lu)")):
        add(lab, "-", [metric(r, "laplace", key)[0] for r in runs], "{:.3e}")
    for case, lab in (("contact-angle-flat", "flat wall"), ("contact-angle-sphere", "sphere R = 10 lu")):
        keys = sorted((k for k in runs[0][case]["metrics"] if k.startswith("theta_")), key=lambda k: float(k[6:]))
        for k in keys:
            add(f"contact angle {k[6:]} deg, {lab} (deg)", k[6:], [metric(r, case, k)[0] for r in runs], "{:.2f}")
    add("doublet F / (gamma R), R = 10 lu, D = 0.25 R, 10 uL", f"{runs[0]['doublet']['doublet_F_yl']:.4g} (YL)",
        [r["doublet"]["doublet_F"] for r in runs])
    steps = runs[0]["volume"]["volume_steps"]
    for key in ("volume", "volume_low_gamma"):
        v0 = runs[0][key]
        lab = f"drop on a grain, gamma = {v0['gamma']:g} lu (u_max {v0['volume_umax']:.2g} lu), {steps:,} steps:"
        add(f"{lab} water volume, max relative drift", "0", [r[key]["volume_drift_max"] for r in runs], "{:.2e}")
        add(f"{lab} max abs(phi - phi_{names[0]})", "0", [r[key]["phi_diff"] for r in runs], "{:.2e}")
        add(f"{lab} max abs(u - u_{names[0]}) / u_max, water (phi > 0.5)", "0",
            [r[key]["du_water"] for r in runs], "{:.2e}")
        add(f"{lab} same in the air (phi < 0.5; rho = rho_g)", "0", [r[key]["du_air"] for r in runs], "{:.2e}")
        add(f"{lab} max abs(p - p_{names[0]}) / max abs(p)", "0", [r[key]["dp"] for r in runs], "{:.2e}")
    walls = [sum(r[c]["wall_s"] for c in ("laplace", "contact-angle-flat", "contact-angle-sphere"))
             + r["doublet"]["doublet_wall_s"] + r["volume"]["volume_wall_s"] + r["volume_low_gamma"]["volume_wall_s"]
             for r in runs]
    add("wall time of all the above (s)", "-", walls, "{:.0f}")
    head = (f"Measured on {device_label} with `{command}` (CI sizes; the validation cases at their ci settings, "
            f"angles {runs[0]['angles']}).\n\n"
            "| quantity | reference | " + " | ".join(names) + " |\n|---|---|" + "---|" * len(names))
    return head + "\n" + "\n".join(rows) + "\n"


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from rev2dike.provenance import device_name, resolve_device
    from rev_sim.lbm.codegen import STORAGES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--storages", default="float32,float16,float16-plain",
                    help="comma-separated, the first is the baseline (" + ", ".join(STORAGES) + ")")
    ap.add_argument("--angles", default="30,90,150")
    ap.add_argument("--volume-steps", type=int, default=3000)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--record", action="store_true", help="write the table into docs/benchmarks.md")
    ap.add_argument("--table-from", type=Path, help="no run: the table (and --record) from a --json file")
    a = ap.parse_args(argv)
    if a.table_from:
        d = json.loads(a.table_from.read_text())
        text = table(d["runs"], d["device"], d["command"].strip())
        print(text)
        if a.record:
            from docsection import write_section  # bench/ is on sys.path when this script runs

            write_section(ROOT / "docs" / "benchmarks.md", text, BEGIN, END)
        return 0
    sts = [s.strip() for s in a.storages.split(",") if s.strip()]
    for s in sts:
        if s not in STORAGES:
            ap.error(f"--storages: {s!r} is not one of {', '.join(STORAGES)}")
    dev = resolve_device(a.device)
    runs = []
    for s in sts:
        print(f"== storage {s}", flush=True)
        r = run_storage(s, dev, a.angles, a.volume_steps, ROOT / "results" / "bench" / "lbm_float16")
        r["angles"] = a.angles
        runs.append(r)
    import numpy as np

    for key in ("volume", "volume_low_gamma"):  # fields against the baseline's, then the arrays are dropped
        b = runs[0][key]
        fl = b["solid"] < 0
        wet, air = fl & (b["phi"] > 0.5), fl & (b["phi"] <= 0.5)
        un = float(np.linalg.norm(b["u"], axis=-1)[fl].max())
        for r in runs:
            v = r[key]
            du = np.linalg.norm(v["u"] - b["u"], axis=-1)
            v.update(phi_diff=float(np.abs(v["phi"] - b["phi"])[fl].max()), du_water=float(du[wet].max()) / un,
                     du_air=float(du[air].max()) / un,
                     dp=float(np.abs(v["p"] - b["p"])[fl].max() / np.abs(b["p"][fl]).max()))
        for r in runs:
            for k in ("phi", "solid", "u", "p"):
                r[key].pop(k)
    cmd = "python bench/lbm_float16.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"device": device_name(dev), "command": cmd, "runs": runs}, indent=2,
                                     default=float) + "\n")
    text = table(runs, device_name(dev), cmd.strip())
    print(text)
    if a.record:
        from docsection import write_section  # bench/ is on sys.path when this script runs

        write_section(ROOT / "docs" / "benchmarks.md", text, BEGIN, END)
    ok = all(r[c]["error"] is None for r in runs for c in ("laplace", "contact-angle-flat", "contact-angle-sphere"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
