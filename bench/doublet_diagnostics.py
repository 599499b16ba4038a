"""Issue #19 item 1: why is the LBM force of a thin liquid bridge between two equal spheres low?

One doublet of ``rev_sim.lbm.capillary_cases`` (the set-up of ``validate doublet``, ci lattice parameters unless
overridden), scaled from the thesis geometry (R = 4 mm grains) by D/R and V/R^3 to a CPU-sized grain radius, run
for a fixed number of steps while recording, every ``--every`` steps:

* the force on grain 0 by Eq. 4.42 (``forces.solver_forces``, delta form; its F_p and F_gamma parts; Omega at
  layer 0 and 2; the stress form at layer 0);
* an independent force: the axial traction through the mid-plane between the grains,
  F_plane = sum over the plane of [-(p - p_air) + gamma delta_s(phi) (1 - n_x^2)] (the same delta form, but where
  the interface crosses the plane at a right angle and no wall is near), and its stress-form twin;
* the Young-Laplace neck force F_neck = 2 pi gamma y* - pi y*^2 Delta p with the sampled neck y* (phi = 1/2) and the
  bulk pressure difference Delta p = p_water - p_air (``measure.phase_pressures``);
* the bridge volume (water of the connected cluster that wets both grains, ``bridge.liquid_clusters``), the water
  outside it, split into a near-wall part (within 3 lu of a grain surface: films on the caps) and the rest, and the
  grain area wetted by phi > 1/2 outside the bridge;
* the neck radius (sampled at the mid-plane), neck / W, the filling angle and the apparent contact angle at the two
  contact lines (a line fitted to the sampled meridian 1..1+W lu from the wall, extrapolated to the sphere), the
  contact angle and H of the Young-Laplace fit of ``bridge.bridge_measures``; max |u|.

At the end: the measured meridian against three Young-Laplace meridians (the reference of ``validate doublet``:
the bridge volume and the imposed angle; the bridge volume and the fitted angle; the bridge through the measured
neck with the measured H = -Delta p / gamma, which gives the contact angle and the volume the measured neck and
pressure imply), a figure of the series and the meridians (``docs/figures/doublet_diag_<tag>.png``) and a JSON of
everything (``--json``).

Usage (2-core CPU: R = 16 lu runs ~30-60 steps/s):

    .venv/bin/python bench/doublet_diagnostics.py --R 16 --point thin --steps 20000 --every 500 \
        --json docs/results/doublet_diag_thin_R16.json
    .venv/bin/python bench/doublet_diagnostics.py --R 16 --point thick --steps 10000
    # points: thin = 4 uL / 1.5 mm, thick = 10 uL / 0.5 mm, ci = 10 uL / 1.5 mm (or --V-ul, --D-mm)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

POINTS = {"thin": (4.0, 1.5), "thick": (10.0, 0.5), "ci": (10.0, 1.5), "mid": (10.0, 1.0)}


def plane_force(st, x_mid: float, gamma: float, W: float, p_air: float, grad) -> dict:
    """Axial traction through the plane x = x_mid (interpolated between the two node planes around it), the force
    one half of the bridge exerts on the other (attractive positive), in the delta form and the stress form."""
    phi, p, solid = st["phi"].astype(np.float64), st["p"].astype(np.float64), st["solid"]
    i0 = int(math.floor(x_mid))
    w1 = x_mid - i0
    out = {}
    vals = {"delta": [], "stress": [], "p": [], "g_delta": []}
    beta, kappa = 12.0 * gamma / W, 1.5 * gamma * W
    for i in (i0, i0 + 1):
        ph, pp, fl = phi[i], p[i], solid[i] < 0
        g = grad[:, i]
        lg = np.sqrt((g ** 2).sum(0))
        nx2 = np.where(lg > 1e-12, g[0] ** 2 / np.maximum(lg, 1e-30) ** 2, 0.0)
        ds = 24.0 / W * ph ** 2 * (ph - 1) ** 2
        fd = gamma * ds * (1 - nx2)
        psi = beta * ph ** 2 * (1 - ph) ** 2
        fs = psi + 0.5 * kappa * lg ** 2 - kappa * g[0] ** 2
        fpress = -(pp - p_air)
        # traction on the half x < x_mid from the half x > x_mid: sigma . e_x with sigma = -p I + Sigma;
        # the bridge pulls the halves together when the traction points to +x (attractive positive)
        vals["p"].append(float(fpress[fl].sum()))
        vals["g_delta"].append(float(fd[fl].sum()))
        vals["delta"].append(float((fpress + fd)[fl].sum()))
        vals["stress"].append(float((fpress + fs)[fl].sum()))
    for k, v in vals.items():
        out[k] = (1 - w1) * v[0] + w1 * v[1]
    return out


def sharp_volume(phi, solid, body, ca, cb, R, sub: int = 4) -> float:
    """``rev_sim.lbm.bridge.sharp_volume`` of the body between the two grains."""
    from rev_sim.lbm.bridge import sharp_volume as sv

    return sv(phi, solid, body, [ca, cb], [R, R], sub=sub)


def local_contact_angles(prof, R: float, W: float, lo: float = 1.0, width: float | None = None) -> dict:
    """Apparent contact angle at each contact line from the sampled meridian: a straight line fitted to the points
    lo .. lo + width lu from the sphere (width W by default), extrapolated to the sphere; theta = angle between
    the line and the sphere's tangent (same convention as theory: y' = cot(delta + theta))."""
    s, y, hd = prof.s, prof.y, prof.half_distance
    width = W if width is None else width
    res = {}
    for side, sg in (("a", -1.0), ("b", 1.0)):
        x = sg * s                     # distance from the mid-plane towards this side's sphere (centre at hd)
        ok = np.isfinite(y) & (x > 0)
        dw = np.sqrt((x - hd) ** 2 + np.nan_to_num(y) ** 2) - R
        sel = ok & (dw >= lo) & (dw <= lo + width)
        if sel.sum() < 3:
            res[side] = (math.nan, math.nan)
            continue
        c1, c0 = np.polyfit(x[sel], y[sel], 1)
        # intersection of y = c0 + c1 x with (x - hd)^2 + y^2 = R^2, the root nearest the mid-plane
        A = 1 + c1 ** 2
        B = 2 * c1 * c0 - 2 * hd
        C = hd ** 2 + c0 ** 2 - R ** 2
        disc = B * B - 4 * A * C
        if disc < 0:
            res[side] = (math.nan, math.nan)
            continue
        xc = (-B - math.sqrt(disc)) / (2 * A)
        yc = c0 + c1 * xc
        delta = math.atan2(yc, hd - xc)
        theta = math.atan2(1.0, c1) - delta
        res[side] = (delta, theta)
    return res


def yl_through_neck(neck: float, H: float, R: float, hd: float) -> dict:
    """``rev_sim.lbm.bridge.bridge_through_neck``: the Young-Laplace bridge through the measured neck and H."""
    from rev_sim.lbm.bridge import bridge_through_neck

    return bridge_through_neck(neck, H, R, hd)


def sample(sim, ca, cb, R, W, gamma, t, full=False) -> dict:
    from rev_sim.lbm.bridge import bridge_measures, extract_profile, liquid_clusters
    from rev_sim.lbm.forces import solver_forces
    from rev_sim.lbm.measure import gradient, phase_pressures

    st = sim.numpy()
    phi, solid = st["phi"], st["solid"]
    fl = solid < 0
    r = {"t": int(t)}
    for layer in (0, 2):
        f = solver_forces(sim, tension="delta", layer=layer)
        r[f"F_L{layer}"] = float(f.F[0, 0])
        r[f"Fb_L{layer}"] = float(-f.F[1, 0])
        if layer == 0:
            r["Fp_L0"], r["Fg_L0"] = float(f.F_p[0, 0]), float(f.F_gamma[0, 0])
    r["F_stress_L0"] = float(solver_forces(sim, tension="stress", layer=0).F[0, 0])
    pp = phase_pressures(phi, st["p"], solid, away=2)
    if not math.isfinite(pp["dp"]):   # no bulk water 2 nodes from the walls (thin neck): phi > 0.9, median air
        w, g_ = fl & (phi > 0.9), fl & (phi < 0.01)
        if w.any() and g_.any():
            pp = {"p_water": float(st["p"][w].mean()), "p_air": float(np.median(st["p"][g_]))}
            pp["dp"] = pp["p_water"] - pp["p_air"]
    r["p_water"], r["p_air"], r["dp"] = pp["p_water"], pp["p_air"], pp["dp"]
    grad = gradient(phi)
    x_mid = 0.5 * (ca[0] + cb[0])
    pf = plane_force(st, x_mid, gamma, W, pp["p_air"], grad)
    r.update(F_plane=pf["delta"], F_plane_stress=pf["stress"], F_plane_p=pf["p"], F_plane_g=pf["g_delta"])
    # volumes
    cl = liquid_clusters(phi, solid, W, n_grains=2)
    both = [k for k, g in enumerate(cl.grains) if g == {0, 1}]
    kb = max(both, key=lambda k: cl.volumes[k]) if both else None
    r["V_total"] = float(phi[fl].sum(dtype=np.float64))
    r["V_bridge"] = float(cl.volumes[kb]) if kb is not None else math.nan
    r["V_outside"] = float(cl.outside)
    r["V_other_clusters"] = float(sum(v for k, v in enumerate(cl.volumes) if k != kb))
    r["n_clusters"] = cl.n
    # outside water near the grain surfaces (films) vs elsewhere
    idx = np.indices(phi.shape, dtype=np.float32)
    da = np.sqrt(sum((idx[a] - ca[a]) ** 2 for a in range(3))) - R
    db = np.sqrt(sum((idx[a] - cb[a]) ** 2 for a in range(3))) - R
    near = fl & (np.minimum(da, db) < 3.0)
    inbr = np.zeros(phi.shape, bool)
    if kb is not None:
        from rev_sim.lbm.bridge import _dilate

        inbr = _dilate(cl.labels == kb + 1, int(math.ceil(1.5 * W)), cube=True) & fl
    r["V_sharp"] = sharp_volume(phi, solid, cl.labels == kb + 1, ca, cb, R) if kb is not None else math.nan
    r["V_film_near_wall"] = float(phi[near & ~inbr].sum(dtype=np.float64))
    r["V_far"] = float(phi[fl & ~near & ~inbr].sum(dtype=np.float64))
    # wetted wall area outside the bridge: boundary fluid nodes next to a grain with phi > 1/2, not in the bridge
    adj = fl & (np.minimum(da, db) < 1.0)
    r["film_nodes_phi_gt_half"] = int((adj & ~inbr & (phi > 0.5)).sum())
    r["film_phi_max"] = float(phi[near & ~inbr].max()) if (near & ~inbr).any() else 0.0
    r["phi_gas_max_far"] = float(phi[fl & ~near & ~inbr].max()) if (fl & ~near & ~inbr).any() else 0.0
    u = st["u"]
    r["umax"] = float(np.sqrt((u.astype(np.float64) ** 2).sum(-1 if u.shape[-1] == 3 else 0)).max())
    # geometry
    try:
        prof = extract_profile(phi, solid, ca, cb, R, ds=0.25)
        i0 = int(np.argmin(np.abs(prof.s)))
        r["neck"] = float(prof.y[i0])
        hd = prof.half_distance
        between = np.isfinite(prof.y) & (np.abs(prof.s) < hd - R)
        r["neck_min"] = float(np.nanmin(prof.y[between])) if between.any() else math.nan
        ang = local_contact_angles(prof, R, W)
        r["delta_a"], r["theta_local_a"] = ang["a"]
        r["delta_b"], r["theta_local_b"] = ang["b"]
        ang2 = local_contact_angles(prof, R, W, lo=0.5 * W, width=W)
        r["theta_local2_a"], r["theta_local2_b"] = ang2["a"][1], ang2["b"][1]
        r["F_neck"] = 2 * math.pi * gamma * r["neck"] - math.pi * r["neck"] ** 2 * pp["dp"]
    except Exception as e:  # noqa: BLE001
        prof = None
        r["neck"] = math.nan
        r["profile_error"] = str(e)
    try:
        m = bridge_measures(phi, solid, ca, cb, R, p=st["p"], gamma=gamma, W=W, wall_margin=1.0)
        r.update(neck_fit=m.neck, H_fit=m.H_fit, theta_fit=m.theta, delta_fit=m.delta, fit_rms=m.fit_rms)
    except Exception as e:  # noqa: BLE001
        r.update(neck_fit=math.nan, H_fit=math.nan, theta_fit=math.nan, delta_fit=math.nan, fit_error=str(e))
    if full and prof is not None:
        r["profile_s"] = prof.s.tolist()
        r["profile_y"] = prof.y.tolist()
        r["profile_ystd"] = prof.y_std.tolist()
    return r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--R", type=float, default=16.0)
    ap.add_argument("--point", choices=sorted(POINTS), default="thin")
    ap.add_argument("--V-ul", type=float, default=None, help="volume in uL at R = 4 mm (overrides --point)")
    ap.add_argument("--D-mm", type=float, default=None, help="gap in mm at R = 4 mm (overrides --point)")
    ap.add_argument("--theta", type=float, default=20.0)
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--every", type=int, default=500)
    ap.add_argument("--size", default="ci", help="lattice parameters of capillary_cases.DOUBLET[size]")
    ap.add_argument("--set", action="append", default=[], help="cfg override key=value (e.g. W=5, M=0.05)")
    ap.add_argument("--wetting", default=None, help="sim.wetting_scheme (logistic | thesis | legacy)")
    ap.add_argument("--tag", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--fig", default=None)
    ap.add_argument("--save", default=None, help="npz of the final fields")
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args(argv)

    from rev_sim import theory as T
    from rev_sim.lbm import capillary_cases as C

    cfg = dict(C.DOUBLET[a.size])
    for kv in a.set:
        k, v = kv.split("=")
        cfg[k] = float(v) if k not in ("margin", "margin_r") else int(v)
    Vul, Dmm = POINTS[a.point]
    Vul = a.V_ul if a.V_ul is not None else Vul
    Dmm = a.D_mm if a.D_mm is not None else Dmm
    R = a.R
    dx = C.R_PHYS / R
    D, V = Dmm * 1e-3 / dx, Vul * 1e-9 / dx ** 3
    W, gamma = float(cfg["W"]), float(cfg["gamma"])
    tag = a.tag or f"V{Vul:g}_D{Dmm:g}_R{R:g}"
    th = math.radians(a.theta)
    yl0 = T.solve_bridge(R, D, V, th, 1.0)
    print(f"[{tag}] R={R} D={D:.3f} lu V={V:.1f} lu^3 W={W} gamma={gamma}; YL at seeded V: F/(gR)={yl0.force / R:.4f} "
          f"neck={yl0.neck:.3f} lu (neck/W={yl0.neck / W:.2f}) H R={yl0.H * R:.4f} delta={math.degrees(yl0.delta):.1f}",
          flush=True)
    sim, ca, cb, prm, r0 = C.doublet_setup(R, D, V, a.theta, cfg, device=a.device)
    if a.wetting:
        sim.wetting_scheme = a.wetting
    print(f"[{tag}] shape {sim.shape} ({int(np.prod(sim.shape))} nodes), drop r0={r0:.2f}", flush=True)
    series = []
    t0 = time.perf_counter()
    done = 0
    while True:
        full = done >= a.steps
        r = sample(sim, ca, cb, R, W, gamma, done, full=full)
        r["wall_s"] = time.perf_counter() - t0
        series.append(r)
        print(f"[{tag}] t={done:6d} F={r['F_L0'] / (gamma * R):.4f} (L2 {r['F_L2'] / (gamma * R):.4f}, plane "
              f"{r['F_plane'] / (gamma * R):.4f}, neck-formula {r.get('F_neck', math.nan) / (gamma * R):.4f}) "
              f"Vb={r['V_bridge']:.1f} Vsharp={r['V_sharp']:.1f} Vout={r['V_outside']:.1f} film={r['V_film_near_wall']:.2f} "
              f"neck={r['neck']:.3f} thloc={math.degrees(r.get('theta_local_a', math.nan)):.1f}/"
              f"{math.degrees(r.get('theta_local_b', math.nan)):.1f} thfit={math.degrees(r['theta_fit']):.1f} "
              f"dp={r['dp']:.3e} umax={r['umax']:.2e} {r['wall_s']:.0f}s", flush=True)
        part = Path(str(a.json or ROOT / "docs" / "results" / f"doublet_diag_{tag}.json") + ".partial")
        part.parent.mkdir(parents=True, exist_ok=True)
        part.write_text(json.dumps({"series": series, "ca": ca.tolist(), "cb": cb.tolist(), "R": R, "W": W,
                                    "gamma": gamma, "tag": tag, "theta": a.theta}, default=float))
        if full:
            break
        n = min(a.every, a.steps - done)
        sim.step(n)
        done += n
        d = sim.check_stability()
    last = series[-1]
    # references at the end
    Vb = last["V_bridge"]
    refs = {}
    for name, thr in (("imposed", th), ("fit", last["theta_fit"]),
                      ("local", np.nanmean([last.get("theta_local_a", np.nan), last.get("theta_local_b", np.nan)]))):
        try:
            b = T.solve_bridge(R, D, Vb, float(thr), 1.0)
            x, y = b.profile(150)
            refs[name] = dict(theta=float(thr), F=b.force, Fp=b.force_pressure, Fg=b.force_tension, H=b.H, neck=b.neck,
                              delta=b.delta, dp=-gamma * b.H, profile_x=x.tolist(), profile_y=y.tolist())
        except Exception as e:  # noqa: BLE001
            refs[name] = dict(theta=float(thr), error=str(e))
    try:
        b = T.solve_bridge(R, D, last["V_sharp"], th, 1.0)
        x, y = b.profile(150)
        refs["sharp_imposed"] = dict(theta=th, F=b.force, Fp=b.force_pressure, Fg=b.force_tension, H=b.H,
                                     neck=b.neck, delta=b.delta, profile_x=x.tolist(), profile_y=y.tolist())
    except Exception as e:  # noqa: BLE001
        refs["sharp_imposed"] = dict(theta=th, error=str(e))
    H_p = -last["dp"] / gamma
    thr = yl_through_neck(last["neck"], H_p, R, 0.5 * (cb[0] - ca[0]))
    if math.isfinite(thr.get("delta", math.nan)):
        xs = np.linspace(0, 0.5 * (cb[0] - ca[0]) - R * math.cos(thr["delta"]), 300)   # neck to contact line
        ys = T.profile_from_neck(last["neck"], H_p, xs)
        thr["profile_x"], thr["profile_y"] = xs.tolist(), ys.tolist()
    refs["through_neck_Hp"] = thr
    gR = gamma * R
    summary = dict(tag=tag, R=R, W=W, D=D, V_seed=V, Vul=Vul, Dmm=Dmm, theta_imposed=a.theta, shape=list(sim.shape),
                   steps=done, wall_s=series[-1]["wall_s"], cfg=cfg, wetting=a.wetting,
                   F_over_gR=last["F_L0"] / gR, F_L2_over_gR=last["F_L2"] / gR, F_plane_over_gR=last["F_plane"] / gR,
                   F_neck_over_gR=last.get("F_neck", math.nan) / gR,
                   F_yl_over_gR=refs["imposed"].get("F", math.nan) / R,
                   err_vs_yl=last["F_L0"] / gR / (refs["imposed"].get("F", math.nan) / R) - 1,
                   F_yl_sharp_over_gR=refs["sharp_imposed"].get("F", math.nan) / R,
                   err_vs_yl_sharp=last["F_L0"] / gR / (refs["sharp_imposed"].get("F", math.nan) / R) - 1,
                   neck_yl_sharp=refs["sharp_imposed"].get("neck", math.nan), V_sharp=last["V_sharp"],
                   neck=last["neck"], neck_yl=refs["imposed"].get("neck", math.nan), neck_over_W=last["neck"] / W,
                   H_p=H_p, H_yl=refs["imposed"].get("H", math.nan),
                   film_fraction=last["V_outside"] / last["V_total"],
                   theta_fit_deg=math.degrees(last["theta_fit"]),
                   theta_local_deg=[math.degrees(last.get("theta_local_a", math.nan)),
                                    math.degrees(last.get("theta_local_b", math.nan))],
                   theta_through_neck_deg=math.degrees(thr.get("theta", math.nan)),
                   V_through_neck=thr.get("V", math.nan), V_bridge=Vb)
    print(json.dumps({k: v for k, v in summary.items() if k != "cfg"}, default=float), flush=True)
    out = dict(summary=summary, series=series, refs=refs, ca=ca.tolist(), cb=cb.tolist())
    jp = Path(a.json or ROOT / "docs" / "results" / f"doublet_diag_{tag}.json")
    jp.parent.mkdir(parents=True, exist_ok=True)
    jp.write_text(json.dumps(out, default=float))
    if a.save:
        st = sim.numpy()
        np.savez_compressed(a.save, phi=st["phi"], p=st["p"], solid=st["solid"], ca=ca, cb=cb, R=R)
    plot(out, a.fig or ROOT / "docs" / "figures" / f"doublet_diag_{tag}.png")
    print(f"[{tag}] wrote {jp}", flush=True)


def plot(out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, ser, refs = out["summary"], out["series"], out["refs"]
    R, gamma, W = s["R"], s["cfg"]["gamma"], s["W"]
    gR = gamma * R
    t = np.array([r["t"] for r in ser])
    g = lambda k: np.array([r.get(k, np.nan) for r in ser], float)  # noqa: E731
    fig, ax = plt.subplots(2, 3, figsize=(16, 8.5))
    a = ax[0, 0]
    Fyl = s["F_yl_over_gR"]
    for k, lab, st in (("F_L0", "Eq. 4.42, Omega layer 0", "k-"), ("F_L2", "Eq. 4.42, layer 2", "k--"),
                       ("F_stress_L0", "stress form, layer 0", "k:"), ("F_plane", "mid-plane traction", "b-"),
                       ("F_neck", "2 pi gamma y* - pi y*^2 dp (measured)", "r-"), ("Fp_L0", "F_p (layer 0)", "g-"),
                       ("Fg_L0", "F_gamma (layer 0)", "m-")):
        a.plot(t, g(k) / gR, st, lw=1.2, label=lab)
    a.axhline(Fyl, color="C1", lw=2, alpha=0.6, label="Young-Laplace (V_bridge at end, imposed theta)")
    a.axhline(s["F_yl_sharp_over_gR"], color="C3", lw=2, alpha=0.6, label="Young-Laplace (V_sharp at end)")
    a.set_xlabel("step")
    a.set_ylabel("F / (gamma R)")
    a.set_title(f"{s['tag']}: force, final error {100 * s['err_vs_yl']:+.1f} %")
    a.legend(fontsize=7)
    a = ax[0, 1]
    V0 = g("V_total")[0]
    a.plot(t, g("V_bridge") / V0, "k-", label="V_bridge / V_total(0)")
    a.plot(t, g("V_sharp") / V0, "k--", label="V_sharp (phi > 1/2 body) / V_total(0)")
    a.plot(t, g("V_outside") / V0, "r-", label="outside the bridge")
    a.plot(t, g("V_film_near_wall") / V0, "m--", label="  of it: < 3 lu from a grain (films)")
    a.plot(t, g("V_far") / V0, "c--", label="  of it: elsewhere")
    a.set_xlabel("step")
    a.set_ylabel("fraction of the water")
    a.legend(fontsize=7)
    a.set_title("water")
    a = ax[0, 2]
    a.plot(t, g("neck") / W, "k-", label="neck / W (sampled phi = 1/2)")
    a.plot(t[1:], g("neck")[1:] / W, "k-")
    a.axhline(refs["imposed"].get("neck", np.nan) / W, color="C1", label="Young-Laplace neck / W (V_bridge)")
    a.axhline(refs.get("sharp_imposed", {}).get("neck", np.nan) / W, color="C3", label="Young-Laplace neck / W (V_sharp)")
    a.set_xlabel("step")
    a.set_ylabel("neck / W")
    a2 = a.twinx()
    a2.semilogy(t, g("umax"), "g:", label="max |u| (right)")
    a2.set_ylabel("max |u| (lu)")
    a.legend(fontsize=7, loc="lower left")
    a2.legend(fontsize=7, loc="upper right")
    a = ax[1, 0]
    # (theta_local_* of the JSON, a line fitted to the meridian 1..1+W lu from the wall, reads 50-56 deg at W = 4:
    # it measures the diffuse wall region, not the contact angle, and is not plotted)
    for k, lab, st in (("theta_fit", "Young-Laplace fit of the meridian", "k-"),):
        a.plot(t, np.degrees(g(k)), st, label=lab)
    a.axhline(s["theta_imposed"], color="C1", label="imposed")
    a.axhline(s["theta_through_neck_deg"], color="r", ls="--", label="YL through the final neck with H = -dp/gamma")
    a.set_ylim(0, 60)
    a.set_xlabel("step")
    a.set_ylabel("contact angle (deg)")
    a.legend(fontsize=7)
    a = ax[1, 1]
    a.plot(t, -g("dp") / gamma * R, "k-", label="H R from -dp/gamma (bulk)")
    a.plot(t, g("H_fit") * R, "k--", label="H R of the meridian fit")
    a.axhline(refs["imposed"].get("H", np.nan) * R, color="C1", label="Young-Laplace, V_bridge")
    a.axhline(refs.get("sharp_imposed", {}).get("H", np.nan) * R, color="C3", label="Young-Laplace, V_sharp")
    a.set_xlabel("step")
    a.set_ylabel("H R")
    a.legend(fontsize=7)
    a = ax[1, 2]
    last = ser[-1]
    if "profile_s" in last:
        a.plot(last["profile_s"], last["profile_y"], "k.", ms=3, label="LBM phi = 1/2 (final)")
    cols = {"imposed": "C1", "fit": "C2", "local": "C4", "sharp_imposed": "C3"}
    for name, col in cols.items():
        rr = refs.get(name, {})
        if "profile_x" in rr:
            a.plot(rr["profile_x"], rr["profile_y"], "-", color=col,
                   label=f"YL, {'V_sharp' if name.startswith('sharp') else 'V_bridge'}, "
                         f"theta {math.degrees(rr['theta']):.1f}")
    rr = refs.get("through_neck_Hp", {})
    if "profile_x" in rr:
        xs, ys = np.array(rr["profile_x"]), np.array(rr["profile_y"])
        keep = xs <= 0.5 * (out["cb"][0] - out["ca"][0]) - R * math.cos(rr["delta"]) + 1e-9
        xs, ys = xs[keep], ys[keep]
        a.plot(xs, ys, "r--", lw=1, label=f"YL through LBM neck, H = -dp/gamma (theta {math.degrees(rr['theta']):.1f})")
        a.plot(-xs, ys, "r--", lw=1)
    hd = 0.5 * (out["cb"][0] - out["ca"][0])
    tt = np.linspace(0, 2 * np.pi, 400)
    for sg in (-1, 1):
        a.plot(sg * hd + R * np.cos(tt), R * np.sin(tt), "0.5", lw=0.8)
    a.set_xlim(-(hd - R) - 0.6 * R, (hd - R) + 0.6 * R)
    a.set_ylim(0, 0.7 * R)
    a.set_aspect("equal")
    a.set_xlabel("s (lu)")
    a.set_ylabel("r (lu)")
    a.legend(fontsize=6)
    a.set_title("meridian at the end")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def table_row(path, R=None, W=4.0, gamma=0.02, theta=20.0) -> dict:
    """One row of the before/after table from a run's JSON (final or ``.partial``): the last sample against the
    Young-Laplace bridges of the water volume (before issue #19) and of the sharp volume (after)."""
    from rev_sim import theory as T

    d = json.loads(Path(path).read_text())
    R = float(d.get("R", R if R is not None else d.get("summary", {}).get("R")))
    W = float(d.get("W", d.get("summary", {}).get("W", W)))
    gamma = float(d.get("gamma", d.get("summary", {}).get("cfg", {}).get("gamma", gamma)))
    theta = float(d.get("theta", d.get("summary", {}).get("theta_imposed", theta)))
    ser = d["series"]
    last = ser[-1]
    D = float(d["cb"][0] - d["ca"][0] - 2 * R)
    th = math.radians(theta)
    gR = gamma * R
    row = dict(file=str(path), R=R, D=D, steps=last["t"], wall_s=last.get("wall_s", math.nan), F=last["F_L0"] / gR,
               F_L2=last["F_L2"] / gR, F_plane=last["F_plane"] / gR, F_neck=last.get("F_neck", math.nan) / gR,
               V_water=last["V_bridge"], V_sharp=last["V_sharp"], excess=last["V_bridge"] / last["V_sharp"] - 1,
               outside=last["V_outside"] / last["V_total"], neck_W=last["neck"] / W,
               theta_fit=math.degrees(last.get("theta_fit", math.nan)))
    for key, V in (("water", last["V_bridge"]), ("sharp", last["V_sharp"])):
        try:
            b = T.solve_bridge(R, D, V, th, 1.0)
            row[f"F_yl_{key}"], row[f"neck_yl_{key}"] = b.force / R, b.neck
        except Exception:  # noqa: BLE001
            row[f"F_yl_{key}"], row[f"neck_yl_{key}"] = math.nan, math.nan
        row[f"err_{key}"] = row["F"] / row[f"F_yl_{key}"] - 1
    thr = yl_through_neck(last["neck"], -last["dp"] / gamma, R, 0.5 * (d["cb"][0] - d["ca"][0]))
    row["theta_neck"], row["V_neck"] = math.degrees(thr["theta"]), thr["V"]
    k = [i for i, r in enumerate(ser) if r["t"] <= last["t"] - 1000]
    row["F_drift_per_1000"] = (last["F_L0"] / ser[k[-1]]["F_L0"] - 1) * 1000 / (last["t"] - ser[k[-1]]["t"]) if k \
        else math.nan
    return row


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--table":   # --table run.json [run.json ...]
        for f in sys.argv[2:]:
            r = table_row(f)
            print(f"| {r['R']:g} | {r['D']:.2f} | {r['steps']} | {r['neck_W']:.2f} | {100 * r['outside']:.1f} % | "
                  f"{100 * r['excess']:.0f} % | {r['F']:.3f} | {r['F_L2']:.3f} / {r['F_plane']:.3f} / {r['F_neck']:.3f} | "
                  f"{r['F_yl_water']:.3f} ({100 * r['err_water']:+.1f} %) | {r['F_yl_sharp']:.3f} "
                  f"({100 * r['err_sharp']:+.1f} %) | {r['theta_neck']:.1f} | {100 * r['F_drift_per_1000']:+.2f} % |")
    elif len(sys.argv) == 4 and sys.argv[1] == "--replot":   # --replot run.json fig.png
        plot(json.loads(Path(sys.argv[2]).read_text()), sys.argv[3])
    else:
        main()
