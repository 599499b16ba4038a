"""Speed against error of the Richards solver on the hardest hydraulic case (issue #10): ponded infiltration into
dry soil, cells vs infiltrated volume vs wall time, for initial suctions from 10 kPa to 1 MPa.

A 1-m sand column (VG alpha = 3 1/m, n = 2.5, S_res = 0.05, porosity 0.4, K_sat = 1e-5 m/s, Mualem), impervious
bottom, rain of 5 K_sat on the top for 1 h with ponding at h = 0 (the excess runs off); uniform initial head h0.
Under ponding the infiltration rate of a homogeneous column decreases towards K_sat and never below it (Philip
1957), so I(1 h) >= K_sat * 3600 s = 36 mm: a run below that bound is wrong, whatever the mesh. The table gives
the infiltrated depth, the bound, the steps, failed attempts (step cuts), the water-balance error and the wall time.

    python bench/fem_infiltration_vs_mesh.py               # ~2-3 min on 2 shared cores
    python bench/fem_infiltration_vs_mesh.py --record      # also docs/speed-vs-error.md + docs/figures/sve_*.png
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

BEGIN, END = "<!-- sve-fem-infiltration:begin -->", "<!-- sve-fem-infiltration:end -->"
K_SAT, RAIN, T_END = 1e-5, 5e-5, 3600.0


def rain_column(h0: float, n: int, solver_cls=None, **options):
    """The 1-m column of this bench (n cells, uniform head h0, rain 5 K_sat for 1 h, ponding at h = 0) as a
    RichardsSolver (or ``solver_cls``) with SeepageOptions(dt_initial=60, dt_max=120, h_pond=0, **options)."""
    import numpy as np

    import dike_fem._dolfinx  # noqa: F401
    from mpi4py import MPI
    import dolfinx

    from dike_fem.constitutive import GAMMA_W, HydraulicMaterial
    from dike_fem.scenarios import HydraulicScenario, RainEvent
    from dike_fem.seepage import RichardsSolver, SeepageBoundaries, SeepageOptions
    from dike_fem.seepage_cases import facet_tags
    from surrogate.baselines import VanGenuchten

    mesh = dolfinx.mesh.create_interval(MPI.COMM_WORLD, n, [0.0, 1.0])
    ft = facet_tags(mesh, {1: lambda x: np.isclose(x[0], 0.0), 2: lambda x: np.isclose(x[0], 1.0)})
    mat = HydraulicMaterial(k_sat=K_SAT, porosity=0.4, name="sand",
                            retention=VanGenuchten(alpha=3.0 / GAMMA_W, n=2.5, S_res=0.05))
    sc = HydraulicScenario(t_end=T_END, rain=RainEvent(RAIN, T_END, start=0.0))
    return (solver_cls or RichardsSolver)(mesh, {None: mat}, facet_tags=ft, boundaries=SeepageBoundaries(rain=(2,)),
                                          scenario=sc, initial=h0,
                                          options=SeepageOptions(dt_initial=60.0, dt_max=120.0, h_pond=0.0,
                                                                 **options))


def run(h0: float, n: int) -> dict:
    from dike_fem.constitutive import GAMMA_W
    from rev2dike.errors import InstabilityError

    t0 = time.perf_counter()
    s = rain_column(h0, n)
    err = None
    try:
        s.run()
    except InstabilityError as e:
        err = str(e)
    wall = time.perf_counter() - t0
    infil = s.cumulative_inflow.get("rain surface", 0.0)
    return {"h0": h0, "suction0_kPa": -h0 * GAMMA_W / 1e3, "cells": n, "infiltrated_mm": infil * 1e3,
            "bound_mm": K_SAT * T_END * 1e3, "above_bound": bool(infil >= K_SAT * T_END),
            "surface_node_storage_mm": 1e3 * 0.4 * 0.95 * (0.5 / n), "steps": len(s.history),
            "failed_attempts": len(s.failures), "mass_balance": s.mass_balance_error() if s.history else None,
            "wall_s": wall, "error": err}


def table(rows) -> str:
    lines = ["| s0 (kPa) | cells | infiltrated (mm) | >= K_sat t = 36 mm | surface-node storage (mm) | steps | "
             "failed attempts | water balance | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mb = "-" if r["mass_balance"] is None else f"{r['mass_balance']:.1e}"
        lines.append(f"| {r['suction0_kPa']:.3g} | {r['cells']} | {r['infiltrated_mm']:.3g} | "
                     f"{'yes' if r['above_bound'] else '**no**'} | {r['surface_node_storage_mm']:.3g} | {r['steps']} | "
                     f"{r['failed_attempts']} | {mb} | {r['wall_s']:.1f} |")
    return "\n".join(lines)


def plot(rows, png: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for h0 in sorted({r["h0"] for r in rows}, reverse=True):
        rr = [r for r in rows if r["h0"] == h0]
        lab = f"s0 = {rr[0]['suction0_kPa']:.3g} kPa"
        ax[0].semilogx([r["cells"] for r in rr], [r["infiltrated_mm"] for r in rr], "o-", label=lab)
        ax[1].loglog([r["wall_s"] for r in rr], [max(r["infiltrated_mm"], 1e-3) for r in rr], "o-", label=lab)
    for a in ax:
        a.axhline(K_SAT * T_END * 1e3, color="tab:red", ls=":", lw=1, label="K_sat t (lower bound)")
        a.set_ylabel("infiltrated in 1 h (mm)")
        a.legend(fontsize=7)
    ax[0].set_xlabel("cells (1-m column, P1)")
    ax[1].set_xlabel("wall time (s)")
    fig.suptitle("ponded infiltration into dry sand: cells vs infiltrated volume vs time", fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


def write_section_md(doc: Path, body: str) -> None:
    from docsection import write_section  # bench/ is on sys.path when this script runs

    write_section(doc, body, BEGIN, END)


def main(argv=None) -> int:
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--heads", default="-1,-10,-100", help="initial heads h0 (m), comma-separated")
    ap.add_argument("--cells", default="40,160,640", help="cells of the column, comma-separated")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--record", action="store_true")
    a = ap.parse_args(argv)
    from rev2dike.provenance import code_version, device_name

    t0 = time.perf_counter()
    rows = []
    for h0 in (float(v) for v in a.heads.split(",")):
        for n in (int(v) for v in a.cells.split(",")):
            rows.append(run(h0, n))
            print(json.dumps(rows[-1]), flush=True)
    wall = time.perf_counter() - t0
    md = table(rows)
    png = plot(rows, (root / "docs" / "figures" if a.record else Path(tempfile.gettempdir())) /
               "sve_fem_infiltration.png")
    print(md)
    print(f"figure: {png}")
    dev = device_name("cpu")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"rows": rows, "table_md": md, "wall_s": wall, "device": dev}, indent=2) + "\n")
    if a.record:
        cmd = "python bench/fem_infiltration_vs_mesh.py" + \
              (f" --heads {a.heads}" if a.heads != "-1,-10,-100" else "") + \
              (f" --cells {a.cells}" if a.cells != "40,160,640" else "") + " --record"
        from rev2dike.contract import CaseResult, Metric, record_row

        metrics = {}
        for r in rows:
            t = f"s{r['suction0_kPa']:.3g}kPa_n{r['cells']}"
            metrics[f"infil_mm_{t}"] = Metric(r["infiltrated_mm"], None, "mm", None, None)
            metrics[f"wall_{t}"] = Metric(r["wall_s"], None, "s", None, None)
        res = CaseResult(case="fem-infiltration-vs-mesh", passed=all(r["above_bound"] for r in rows), device=dev,
                         wall_s=wall, code_version=code_version(), metrics=metrics, size="ci",
                         artifacts=[str(png)], checks={"infiltration_above_K_sat_t": all(r["above_bound"] for r in rows)},
                         notes=["1-m sand column, rain 5 K_sat for 1 h with ponding; bound I >= K_sat t = 36 mm"])
        record_row("bench", res, cmd)
        write_section_md(root / "docs" / "speed-vs-error.md",
                      f"Measured with `{cmd}` on {dev} (shared with other jobs), {wall:.0f} s in all, code "
                      f"{code_version()}.\n\n{md}\n\n![](figures/sve_fem_infiltration.png)\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
