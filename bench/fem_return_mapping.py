"""Return-mapping speed (issue #8): closed-form derivatives against the autograd reference.

Three parts (each optional):

* ``--points N,...``: seconds per ``ReturnMapping`` call on N random strain increments from isotropic compression
  (about half the points plastic), both derivative paths, best of ``--repeat``; max relative difference of the
  returned stresses and consistent tangents.
* ``--fos H``: one Griffiths-Lane FoS evaluation (h = H, bisection ``--fos-tol``) with each path: wall time, time
  inside the return mapping (and its share), the FoS, its bracket and the trial sequence (F, converged, iterations);
  with ``--replay`` every return-mapping call of the closed-form run is replayed with the autograd path on the
  same inputs (stresses, tangents, plastic sets compared).
* ``--profile``: cProfile of the FoS evaluation (per path) printed by internal time (top 15).

Usage (2-core CPU)::

    python bench/fem_return_mapping.py --points 1000,4000,16000 --fos 1.0,0.7,0.5 --replay \\
        --json results/bench/rm-speed.json --record     # about 4 min; the row goes to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import json
import time


def _random_case(n: int, seed: int = 0):
    import math

    import numpy as np

    from dike_fem.plasticity import PointParams

    rng = np.random.default_rng(seed)
    sig_n = np.zeros((n, 4))
    sig_n[:, :3] = -rng.uniform(2e4, 1e5, size=(n, 1))
    deps = rng.normal(size=(n, 4)) * 3e-4
    prm = PointParams(np.full(n, 1e8), 0.3, 1e4, math.tan(math.radians(20.0)), 0.0)
    return deps, sig_n, prm


def _rel(a, b):
    import numpy as np

    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def per_call(points, repeat):
    from dike_fem.plasticity import ReturnMapping

    rows = []
    for n in points:
        deps, sig_n, prm = _random_case(n)
        out, times = {}, {}
        for meth in ("autograd", "closed"):
            rm = ReturnMapping(derivatives=meth)
            best = float("inf")
            for _ in range(repeat):
                t = time.perf_counter()
                out[meth] = rm(deps, sig_n, prm)
                best = min(best, time.perf_counter() - t)
            times[meth] = best
            stats = dict(rm.last_stats)
        row = {"n_points": n, "n_plastic": stats["n_plastic"], "local_iterations": stats["local_iterations"],
               "s_autograd": times["autograd"], "s_closed": times["closed"],
               "speedup": times["autograd"] / times["closed"],
               "sigma_rel_diff": _rel(out["closed"][0], out["autograd"][0]),
               "tangent_rel_diff": _rel(out["closed"][1], out["autograd"][1])}
        print(json.dumps(row))
        rows.append(row)
    return rows


def fos_run(h, tol, meth, record=None, profile=False):
    import dike_fem._dolfinx  # noqa: F401
    from dike_fem import plasticity
    from dike_fem.mechanics_cases import _gl_fos

    orig_init, orig_call = plasticity.ReturnMapping.__init__, plasticity.ReturnMapping.__call__
    acc = {"s": 0.0, "calls": 0}

    def init(self, *a, **k):
        k.setdefault("derivatives", meth)
        orig_init(self, *a, **k)

    def call(self, deps, sig_n, prm, want_tangent=True, warm=None):
        t = time.perf_counter()
        out = orig_call(self, deps, sig_n, prm, want_tangent=want_tangent, warm=warm)
        acc["s"] += time.perf_counter() - t
        acc["calls"] += 1
        if record is not None:
            record.append(((deps.copy(), sig_n.copy(), prm, want_tangent,
                            None if warm is None else (warm[0].copy(), warm[1].copy())), out))
        return out

    plasticity.ReturnMapping.__init__, plasticity.ReturnMapping.__call__ = init, call
    pr = None
    try:
        if profile:
            import cProfile

            pr = cProfile.Profile()
            pr.enable()
        t = time.perf_counter()
        _, res = _gl_fos(h, tol)
        wall = time.perf_counter() - t
        if pr is not None:
            pr.disable()
    finally:
        plasticity.ReturnMapping.__init__, plasticity.ReturnMapping.__call__ = orig_init, orig_call
    if pr is not None:
        import pstats

        print(f"--- cProfile, derivatives={meth} (cProfile overhead inflates the small calls) ---")
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    row = {"derivatives": meth, "h": h, "cells": res.n_cells, "fos": res.fos, "F_lo": res.F_lo, "F_hi": res.F_hi,
           "wall_s": wall, "return_mapping_s": acc["s"], "return_mapping_calls": acc["calls"],
           "return_mapping_share": acc["s"] / wall,
           "trials": [(round(tr["F"], 12), bool(tr["converged"]), tr["iterations"]) for tr in res.trials]}
    print(json.dumps({k: v for k, v in row.items() if k != "trials"}))
    return row


def replay(record):
    """Every recorded (closed-form) call again with the autograd path: max relative differences."""
    import numpy as np

    from dike_fem.plasticity import ReturnMapping

    rm = ReturnMapping(derivatives="autograd")
    ds, dt, dplastic, t_ref = 0.0, 0.0, 0, 0.0
    ds_conv, dt_conv, n_diff, n_diff_unconv = 0.0, 0.0, 0, 0
    for (deps, sig_n, prm, wt, warm), (sig, Ct, plastic, _) in record:
        t = time.perf_counter()
        s2, C2, p2, _ = rm(deps, sig_n, prm, want_tangent=wt, warm=warm)
        t_ref += time.perf_counter() - t
        es = np.abs(sig - s2).max(1) / max(np.abs(s2).max(), 1e-300)
        et = np.zeros(len(sig))
        if wt:
            et = np.abs(Ct - C2).reshape(len(Ct), -1).max(1) / np.abs(C2).reshape(len(C2), -1).max(1)
        ds, dt = max(ds, float(es.max())), max(dt, float(et.max()))
        dplastic += int((plastic != p2).sum())
        # the points that differ by more than round-off: is the local Newton converged there? (points are
        # independent in the batched Newton, so one point alone follows the same iterations)
        conv = np.ones(len(sig), dtype=bool)
        for i in np.nonzero((es > 1e-9) | (et > 1e-9))[0]:
            w = None if warm is None else (warm[0][i:i + 1], warm[1][i:i + 1])
            rm(deps[i:i + 1], sig_n[i:i + 1], prm.subset([i]), want_tangent=False, warm=w)
            conv[i] = rm.last_stats["unconverged"] == 0 and rm.last_stats["tip_returns"] == 0
            n_diff += 1
            n_diff_unconv += int(not conv[i])
        ds_conv = max(ds_conv, float(es[conv].max()))
        dt_conv = max(dt_conv, float(et[conv].max()))
    row = {"calls": len(record), "sigma_rel_diff": ds, "tangent_rel_diff_per_point": dt,
           "points_differing_over_1e-9": n_diff, "of_which_local_newton_unconverged": n_diff_unconv,
           "sigma_rel_diff_converged_points": ds_conv, "tangent_rel_diff_converged_points": dt_conv,
           "plastic_set_differences": dplastic, "autograd_replay_s": t_ref}
    print(json.dumps(row))
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="", help="comma-separated N for the per-call timing")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fos", default="", help="comma-separated mesh sizes h of the Griffiths-Lane FoS")
    ap.add_argument("--fos-tol", type=float, default=0.01)
    ap.add_argument("--methods", default="autograd,closed")
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", default="")
    ap.add_argument("--record", action="store_true", help="upsert the row in docs/benchmarks.md")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = {}
    if a.points:
        out["per_call"] = per_call([int(v) for v in a.points.split(",")], a.repeat)
    out["fos"], out["replay"], out["fos_compare"] = [], [], []
    for h in [float(v) for v in a.fos.split(",")] if a.fos else []:
        runs = []
        for meth in a.methods.split(","):
            rec = [] if (a.replay and meth == "closed") else None
            runs.append(fos_run(h, a.fos_tol, meth, rec, a.profile))
            if rec is not None:
                out["replay"].append(dict(h=h, **replay(rec)))
                del rec
        out["fos"] += runs
        if len(runs) == 2:
            r0, r1 = runs
            cmp_ = {"h": h, "same_trials": [t[:2] for t in r0["trials"]] == [t[:2] for t in r1["trials"]],
                    "same_iterations": r0["trials"] == r1["trials"], "fos_diff": r1["fos"] - r0["fos"],
                    "fos_speedup": r0["wall_s"] / r1["wall_s"],
                    "return_mapping_speedup": r0["return_mapping_s"] / r1["return_mapping_s"]}
            print(json.dumps(cmp_))
            out["fos_compare"].append(cmp_)
    from rev2dike.provenance import code_version, device_name

    out["machine"] = device_name("cpu")
    out["code_version"] = code_version()
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    if a.record:
        record(a, out, time.perf_counter() - t0)


def record(a, out, wall):
    from rev2dike.contract import CaseResult, Metric, record_row

    M = lambda v, unit="-": Metric(v, None, unit, None, None)  # noqa: E731
    metrics, ok = {}, True
    for r in out.get("per_call", []):
        n = r["n_points"]
        metrics[f"s_per_call_autograd_n{n}"] = M(r["s_autograd"], "s")
        metrics[f"s_per_call_closed_n{n}"] = M(r["s_closed"], "s")
        metrics[f"speedup_n{n}"] = M(r["speedup"])
        ok &= r["sigma_rel_diff"] < 1e-9 and r["tangent_rel_diff"] < 1e-9
    for c in out.get("fos_compare", []):
        h = f"h{c['h']:g}"
        ra, rc = [r for r in out["fos"] if r["h"] == c["h"]]
        metrics[f"cells_{h}"] = M(rc["cells"], "cells")
        metrics[f"fos_{h}"] = M(rc["fos"])
        metrics[f"s_per_fos_autograd_{h}"] = M(ra["wall_s"], "s")
        metrics[f"s_per_fos_closed_{h}"] = M(rc["wall_s"], "s")
        metrics[f"rm_share_autograd_{h}"] = M(ra["return_mapping_share"])
        metrics[f"rm_share_closed_{h}"] = M(rc["return_mapping_share"])
        metrics[f"fos_speedup_{h}"] = M(c["fos_speedup"])
        ok &= c["same_trials"] and c["fos_diff"] == 0.0
    for rp in out.get("replay", []):
        h = f"h{rp['h']:g}"
        metrics[f"replay_sigma_rel_diff_converged_{h}"] = M(rp["sigma_rel_diff_converged_points"])
        metrics[f"replay_points_differing_{h}"] = M(rp["points_differing_over_1e-9"])
        metrics[f"replay_differing_unconverged_{h}"] = M(rp["of_which_local_newton_unconverged"])
        ok &= rp["sigma_rel_diff_converged_points"] < 1e-9 and rp["plastic_set_differences"] == 0
    cmd = "python bench/fem_return_mapping.py" + (f" --points {a.points}" if a.points else "") + \
        (f" --fos {a.fos}" if a.fos else "") + (" --replay" if a.replay else "") + " --record"
    res = CaseResult(case="fem-return-mapping", passed=bool(ok), device=out["machine"], wall_s=wall,
                     code_version=out["code_version"], metrics=metrics, size="ci", artifacts=[],
                     checks={"same_fos_and_trials_and_round_off": bool(ok)},
                     notes=["closed-form vs autograd derivatives of the Abbo-Sloan Mohr-Coulomb return mapping"])
    record_row("bench", res, cmd)


if __name__ == "__main__":
    main()
