"""Conductivity at the quadrature points of the Richards solver (issue #8): ``SeepageOptions.conductivity`` =
"gauss" (K of the head interpolated at the Gauss points), "interpolated" (K at the vertices, interpolated
linearly to the Gauss points) and "loglinear" (ln K linear between the vertices, integrated exactly over the
cell), on the two cases that pull in opposite directions:

* ponded infiltration into dry sand (the column of ``bench/fem_infiltration_vs_mesh.py``: rain 5 K_sat for 1 h,
  ponding at h = 0, lower bound K_sat t = 36 mm) from s0 = 10 kPa, 98 kPa, 1 MPa on 40/160/640 cells;
* Tracy's analytic infiltration into a dry Gardner column (``validate richards-1d`` set-up: t = 2e4 s,
  dt_max = 2 * 2000 s/m * dz, lumped storage): theta L2 error and observed order.

For "interpolated" two Newton Jacobians exist ("exact": sum_i N_i K'(h_i) w_i; "gauss": (sum_i N_i K'(h_i)) w,
``--variants interpolated/gauss``). Results: docs/seepage.md, "Conductivity" (about 3 min on 2 cores).

    python bench/fem_conductivity.py [--json F] [--tracy 25,50,100,200] [--cells 40,160,640] [--variants ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))   # fem_infiltration_vs_mesh
K_SAT, RAIN, T_END = 1e-5, 5e-5, 3600.0
VARIANTS = (("gauss", "exact"), ("interpolated", "exact"), ("loglinear", "exact"))
# also measured: "interpolated/gauss" (the approximate Jacobian; slow: run it with --cells 40,160)


def _solver_cls(jac: str):
    from dike_fem.seepage import RichardsSolver

    return type("RichardsSolverJ", (RichardsSolver,), {"interpolated_jacobian": jac})


def dry(h0: float, n: int, conductivity: str, jac: str) -> dict:
    from fem_infiltration_vs_mesh import rain_column

    from dike_fem.constitutive import GAMMA_W
    from rev2dike.errors import InstabilityError

    t0 = time.perf_counter()
    s = rain_column(h0, n, _solver_cls(jac), conductivity=conductivity)
    err = None
    try:
        s.run()
    except InstabilityError as e:
        err = str(e)
    summ = s.summary()
    return {"case": "dry", "conductivity": conductivity, "jacobian": jac, "h0": h0,
            "suction0_kPa": -h0 * GAMMA_W / 1e3, "cells": n,
            "infiltrated_mm": 1e3 * s.cumulative_inflow.get("rain surface", 0.0), "steps": summ["steps"],
            "newton_its": summ["newton_its"], "linear_solves": summ["linear_solves"], "failed": summ["cuts"],
            "mass_balance": summ["mass_balance_error"] if s.history else None,
            "wall_s": time.perf_counter() - t0, "error": err}


def tracy(n: int, conductivity: str, jac: str, t_end: float = 2.0e4, dt_factor: float = 2.0) -> dict:
    from dike_fem import seepage_cases as sc

    p = dict(sc.TRACY)
    t0 = time.perf_counter()
    import dike_fem.seepage as seep

    orig = seep.RichardsSolver
    seep.RichardsSolver = _solver_cls(jac)   # tracy_column imports RichardsSolver from dike_fem.seepage
    try:
        s, _ = sc.tracy_column(n, dt_max=dt_factor * 2000.0 / n, options=dict(conductivity=conductivity))
    finally:
        seep.RichardsSolver = orig
    s.run(t_end)
    e = sc.tracy_errors(s, p)
    summ = s.summary()
    return {"case": "tracy", "conductivity": conductivity, "jacobian": jac, "n": n, "theta_l2": e["theta_l2"],
            "h_l2_rel": e["h_l2_rel"], "dv_rel": e["dv_num"] / e["dv_exact"] - 1, "steps": summ["steps"],
            "newton_its": summ["newton_its"], "failed": summ["cuts"], "mass_balance": summ["mass_balance_error"],
            "wall_s": time.perf_counter() - t0}


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--heads", default="-1,-10,-100")
    ap.add_argument("--cells", default="40,160,640")
    ap.add_argument("--tracy", default="25,50,100,200")
    ap.add_argument("--variants", default=",".join(f"{c}/{j}" for c, j in VARIANTS),
                    help="conductivity/jacobian pairs, comma-separated")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    rows = []
    for cond, jac in (v.split("/") for v in a.variants.split(",")):
        for n in (int(v) for v in a.tracy.split(",") if v):
            rows.append(tracy(n, cond, jac))
            print(json.dumps(rows[-1]), flush=True)
        tr = [r for r in rows if r["case"] == "tracy" and r["conductivity"] == cond and r["jacobian"] == jac]
        if len(tr) >= 2:
            e, dz = np.array([r["theta_l2"] for r in tr]), 1.0 / np.array([r["n"] for r in tr])
            print(f"# tracy {cond}/{jac}: observed order (last 3) "
                  f"{np.polyfit(np.log(dz[-3:]), np.log(e[-3:]), 1)[0]:.2f}", flush=True)
        for h0 in (float(v) for v in a.heads.split(",") if v):
            for n in (int(v) for v in a.cells.split(",") if v):
                rows.append(dry(h0, n, cond, jac))
                print(json.dumps(rows[-1]), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
