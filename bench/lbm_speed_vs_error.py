"""Speed against error of the phase-field LBM (issue #10): the doublet capillary force against Young-Laplace.

Sweep 1, resolution: lattice nodes per grain radius R (lu) at the fixed physical doublet of the thesis
(section 4.7.1: R = 4 mm grains, gap D = 1 mm, theta = 20 deg; V = 0.4 R^3, i.e. 25.6 uL: the 10 uL bridge
(0.156 R^3) dissolves into the diffuse interface below R = 12 lu with W = 4), all scaled with R, W = 4:
relative error of the axial capillary force |F_LBM / F_YL - 1| (F_LBM: Eq. 4.42 on the grain,
:func:`rev_sim.lbm.forces.solver_forces`; F_YL: :func:`rev_sim.theory.solve_bridge` for the bridge volume the
LBM holds), steps to converge (force stationary within ``tol``) and wall time.
Sweep 2, interface: W (lu) and the lattice surface tension gamma_lu at fixed R: error vs steps and time.

    python bench/lbm_speed_vs_error.py --device cpu --json results/bench/lbm_error_cpu.json --record
    python bench/lbm_speed_vs_error.py --device cuda --gpu --json results/bench/lbm_error_gpu.json   # GPU sizes

``--record`` writes a row ``lbm-speed-vs-error`` into docs/benchmarks.md (rev2dike.contract.record_row) and the plot
into docs/figures/. Uses :func:`rev_sim.lbm.capillary_cases.doublet_run` (the ``doublet`` validation's set-up).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

CPU = dict(R=(8.0, 10.0, 12.0, 14.0), R_sweep2=10.0, W=(3.0, 4.0, 5.0), gamma=(0.01, 0.02, 0.04),
           max_steps=6000, min_steps=1000, check_every=250, tol=1e-3)
GPU = dict(R=(8.0, 12.0, 16.0, 24.0), R_sweep2=16.0, W=(3.0, 4.0, 6.0), gamma=(0.01, 0.02, 0.05),
           max_steps=60000, min_steps=3000, check_every=500, tol=2e-4)
# --convergence: the doublet force alone at larger radii on the CPU (W = 4, gamma_lu = 0.02), converged tighter
CONV = dict(max_steps=20000, min_steps=2000, check_every=500, tol=2e-4)
GAP_OVER_R = 1.0 / 4.0                 # 1 mm gap at R = 4 mm
V_OVER_R3 = 0.4                        # V = 0.4 R^3 (25.6 uL at R = 4 mm): a bridge resolved with W = 4 from R = 8
THETA = 20.0


def _cfg(sweep, W, gamma):
    return dict(gamma=gamma, W=W, rho_l=1.0, rho_g=0.1, nu_l=0.2, nu_g=0.2, M=0.1, max_steps=sweep["max_steps"],
                min_steps=sweep["min_steps"], check_every=sweep["check_every"], tol=sweep["tol"], margin=4, margin_r=3)


def run_point(R, W, gamma, sweep, device):
    from rev_sim.lbm.capillary_cases import doublet_run

    t0 = time.perf_counter()
    r = doublet_run(R, GAP_OVER_R * R, V_OVER_R3 * R ** 3, THETA, _cfg(sweep, W, gamma), device=device)
    wall = time.perf_counter() - t0
    f, fyl = r["F_delta_L0"], r.get("F_yl", math.nan)
    nodes = int(math.prod(r["shape"]))
    return {"R": R, "W": W, "gamma": gamma, "F_over_gammaR": f, "F_yl_over_gammaR": fyl,
            "rel_err": abs(f / fyl - 1.0) if fyl and math.isfinite(fyl) else math.nan, "steps": r["steps"],
            "converged": bool(r["converged"]), "wall_s": wall, "nodes": nodes,
            "MLUPS": nodes * r["steps"] / max(r["wall_s"], 1e-9) / 1e6, "V_bridge": r.get("V_bridge", math.nan)}


def _plot(rows1, rows2, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    R = [r["R"] for r in rows1]
    ax[0].loglog(R, [r["rel_err"] for r in rows1], "o-", label="|F/F_YL - 1|")
    ax[0].set_xlabel("R (lattice nodes per grain radius)")
    ax[0].set_ylabel("force error")
    a2 = ax[0].twinx()
    a2.loglog(R, [r["wall_s"] for r in rows1], "s--", color="C1", label="wall time")
    a2.set_ylabel("time to converge (s)", color="C1")
    ax[0].set_title(f"doublet D = R/4, V = {V_OVER_R3:.3g} R^3, theta = {THETA:g} deg, W = 4")
    for key, mk in (("W", "o-"), ("gamma", "s-")):
        rs = [r for r in rows2 if r["sweep"] == key]
        ax[1].plot([r["steps"] for r in rs], [r["rel_err"] for r in rs], mk, label=f"{key} sweep")
        for r in rs:
            ax[1].annotate(f"{key}={r[key]:g}", (r["steps"], r["rel_err"]), fontsize=8)
    ax[1].set_xlabel("steps to converge")
    ax[1].set_ylabel("force error")
    ax[1].set_title(f"R = {rows2[0]['R']:g}: interface width W and gamma_lu")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--gpu", action="store_true", help="the GPU sizes (R up to 32 lu)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=Path("results/bench/lbm_speed_vs_error"))
    ap.add_argument("--record", action="store_true", help="row in docs/benchmarks.md, plot in docs/figures")
    ap.add_argument("--convergence", default="",
                    help="comma-separated radii (lu): only the doublet force error vs R (W = 4, gamma_lu = 0.02, "
                         "tol 2e-4), printed and written to --json; e.g. 16,20,24 (~15 min on 2 CPU cores)")
    a = ap.parse_args(argv)
    if a.convergence:
        from rev2dike.provenance import device_name, resolve_device

        dev = resolve_device(a.device)
        rows = []
        for R in (float(x) for x in a.convergence.split(",")):
            rows.append(run_point(R, 4.0, 0.02, CONV, dev))
            print(json.dumps(rows[-1]), flush=True)
        print("| R (lu) | nodes | F/(gamma R) | F_YL/(gamma R) | error | steps | converged | wall s |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['R']:g} | {r['nodes']} | {r['F_over_gammaR']:.4g} | {r['F_yl_over_gammaR']:.4g} | "
                  f"{100 * r['rel_err']:.2f} % | {r['steps']} | {r['converged']} | {r['wall_s']:.0f} |")
        if a.json:
            a.json.parent.mkdir(parents=True, exist_ok=True)
            a.json.write_text(json.dumps({"device": device_name(dev), "convergence": rows}, indent=2) + "\n")
        return 0
    from rev2dike.contract import CaseResult, Metric, format_table, record_row
    from rev2dike.provenance import ROOT, code_version, device_name, resolve_device

    device = resolve_device(a.device)
    sweep = GPU if a.gpu else CPU
    t0 = time.perf_counter()
    rows1, rows2, cache = [], [], {}

    def point(R, W, g):
        key = (R, W, g)
        if key not in cache:
            cache[key] = run_point(R, W, g, sweep, device)
            print(json.dumps(cache[key]), flush=True)
        return dict(cache[key])

    for R in sweep["R"]:
        rows1.append(point(R, 4.0, 0.02))
    for W in sweep["W"]:
        rows2.append(dict(point(sweep["R_sweep2"], W, 0.02), sweep="W"))
    for g in sweep["gamma"]:
        rows2.append(dict(point(sweep["R_sweep2"], 4.0, g), sweep="gamma"))
    out = ROOT / "docs" / "figures" if a.record else a.out
    out.mkdir(parents=True, exist_ok=True)
    fig = out / ("lbm_speed_vs_error_gpu.png" if a.gpu else "lbm_speed_vs_error.png")
    _plot(rows1, rows2, fig)
    metrics = {}
    for r in rows1:
        t = f"R{r['R']:g}"
        metrics[f"err_{t}"] = Metric(r["rel_err"], None, "-", None, None)
        metrics[f"steps_{t}"] = Metric(r["steps"], None, "steps", None, None)
        metrics[f"wall_{t}"] = Metric(r["wall_s"], None, "s", None, None)
    for r in rows2:
        t = f"R{r['R']:g}_W{r['W']:g}_g{r['gamma']:g}"
        if f"err_{t}" not in metrics and not (r["W"] == 4.0 and r["gamma"] == 0.02 and r["R"] in sweep["R"]):
            metrics[f"err_{t}"] = Metric(r["rel_err"], None, "-", None, None)
            metrics[f"steps_{t}"] = Metric(r["steps"], None, "steps", None, None)
    res = CaseResult(case="lbm-speed-vs-error", passed=all(r["converged"] and math.isfinite(r["rel_err"])
                                                          for r in rows1 + rows2),
                     device=device_name(device), wall_s=time.perf_counter() - t0, code_version=code_version(),
                     metrics=metrics, checks={}, size="gpu" if a.gpu else "ci", artifacts=[str(fig)],
                     notes=["doublet (capillary_cases.doublet_run), D = R/4, V = 0.4 R^3, theta = 20 deg"],
                     error=None, options={})
    print(format_table([res]))
    lines = ["| R (lu) | W | gamma_lu | nodes | F/(gamma R) | F_YL/(gamma R) | error | steps | converged | wall s | MLUPS |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows1 + [r for r in rows2 if (r["R"], r["W"], r["gamma"]) not in {(x["R"], x["W"], x["gamma"])
                                                                              for x in rows1}]:
        lines.append(f"| {r['R']:g} | {r['W']:g} | {r['gamma']:g} | {r['nodes']} | {r['F_over_gammaR']:.4g} | "
                     f"{r['F_yl_over_gammaR']:.4g} | {r['rel_err']:.3g} | {r['steps']} | {r['converged']} | "
                     f"{r['wall_s']:.1f} | {r['MLUPS']:.3g} |")
    print("\n".join(lines))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"result": res.to_dict(), "resolution": rows1, "interface": rows2,
                                      "table_md": "\n".join(lines)}, indent=2) + "\n")
    if a.record:
        cmd = "python bench/lbm_speed_vs_error.py --device " + a.device + (" --gpu" if a.gpu else "")
        record_row("bench", res, cmd)
    return 0 if res.passed else 1


if __name__ == "__main__":
    sys.exit(main())
