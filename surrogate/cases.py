"""Validation and benchmark cases of the surrogate (see rev2dike.contract; heavy imports go inside the functions).

* ``surrogate-physics`` (validate): the constraints built into the architecture hold for *arbitrary* weights
  (randomly initialised and perturbed production-size ensembles), on dense grids: monotone retention with positive
  capacity, drying >= wetting, scanning curves inside the main loop, loop closure, p_cap = 0 at S_r = 0 and 1,
  0 <= chi <= 1, and derivatives equal to finite differences.
* ``surrogate-speed`` (bench): evaluations per second of the batched quadrature-point evaluator (S_r and dS_r/ds;
  and the full ``evaluate``: suction, p_cap, chi with derivatives, spreads and the OOD flag).
"""

from rev2dike.contract import Case, Option

CASES: list[Case] = [
    Case("surrogate-physics", "validate", "surrogate.cases:physics",
         "surrogate constraints for arbitrary weights: monotone, ordered, inside the loop, closing, bounded, exact derivatives",
         sizes=("ci", "paper"), options=(Option("models", int, 4, "random ensembles to test"),)),
    Case("surrogate-speed", "bench", "surrogate.cases:speed",
         "batched surrogate evaluations per second at quadrature points (values + derivatives)",
         sizes=("ci", "paper"),
         options=(Option("points", int, 0, "points per batch (0: 20,000 for ci, 1,000,000 for paper)"),
                  Option("model", str, "", "trained model file (default: an untrained production-size ensemble)"))),
]

D50, GAMMA = 5e-5, 0.072


def _random_model(seed: int, members: int = 5, jitter: float = 0.6):
    import numpy as np
    import torch

    from surrogate import model as M
    from surrogate.api import CARD_SCHEMA, Surrogate, build_members

    torch.manual_seed(seed)
    cfg = {"K": 4, "width": 32, "head_width": 48, "n_members": members, "l_centre": 4.0, "X_REF": M.X_REF}
    mems = build_members(cfg)
    with torch.no_grad():
        for m in mems:
            for p in m.parameters():
                p.add_(jitter * torch.randn_like(p))
    norm = {"mean": [0.42, float(np.cos(np.radians(25))), float(np.cos(np.radians(40)))], "std": [0.03, 0.05, 0.1]}
    env = {"cond_min": [0.38, 15.0, 25.0], "cond_max": [0.46, 35.0, 50.0], "cond_pad_floor": [0.01, 2.0, 2.0],
           "cond_mean": [0.42, 25.0, 40.0], "cond_scale": [0.03, 6.0, 8.0], "train_soils": [[0.42, 25.0, 40.0]],
           "ood_radius": 1.5, "Sr_min": 0.05, "x_min": 0.05, "x_max": 40.0}
    return Surrogate(mems, cfg, norm, env, {"schema": CARD_SCHEMA}, D50=D50, gamma=GAMMA)


def _walk(m, st, path):
    import numpy as np

    for s in path:
        st = m.update(np.full(len(st), s), st)
    return st


def physics(ctx) -> None:
    import numpy as np
    import torch

    torch.set_num_threads(1)  # small tensors: one thread is fastest, and the CI machine is shared

    n_models = int(ctx.options.get("models", 4))
    dense = 4000 if ctx.size == "ci" else 100_000
    s = np.geomspace(1.0, 3e5, dense)
    worst = {"monotone": 0.0, "order": 0.0, "inside": 0.0, "closure": 0.0, "p_ends": 0.0, "chi_range": 0.0,
             "deriv": 0.0, "capacity_min": np.inf}
    for seed in range(n_models):
        m = _random_model(seed)
        mk = lambda n, b="drying": m.initial_state(n, b, 0.41, 22.0, 38.0)  # noqa: E731
        Sd, Sw = m.Sr(s, mk(s.size)), m.Sr(s, mk(s.size, "wetting"))
        worst["order"] = max(worst["order"], float(np.max(Sw - Sd)))
        for S in (Sd, Sw):
            worst["monotone"] = max(worst["monotone"], float(np.max(np.diff(S))))
        worst["capacity_min"] = min(worst["capacity_min"], float(np.min(-m.dSr_ds(s, mk(s.size)))),
                                    float(np.min(-m.dSr_ds(s, mk(s.size, "wetting")))))
        # scanning curves from reversals on both main curves, evaluated on the dense grid
        for s_rev in (300.0, 2000.0, 8000.0):
            for path in ([10.0, s_rev, 0.5 * s_rev], [10.0, 4 * s_rev, 0.1 * s_rev, 0.3 * s_rev]):
                st = _walk(m, mk(1), path)
                big = mk(s.size)
                big.direction = np.repeat(st.direction, s.size)
                big.members = [{k: v.expand((s.size,) + v.shape[1:]).clone() for k, v in sm.items()}
                               for sm in st.members]
                S = m.Sr(s, big)
                worst["inside"] = max(worst["inside"], float(np.max(S - Sd)), float(np.max(Sw - S)))
                worst["monotone"] = max(worst["monotone"], float(np.max(np.diff(S))))
        # loop closure: dry to s1, wet to s2, dry back past s1: back on the main drying curve
        s1, s2 = 4000.0, 1000.0
        st = _walk(m, mk(1), list(np.geomspace(10, s1, 15)) + list(np.geomspace(s1, s2, 8))[1:]
                   + list(np.geomspace(s2, 1.5 * s1, 10))[1:])
        x = np.array([2.0 * s1])
        st2 = _walk(m, st, [2.0 * s1])
        worst["closure"] = max(worst["closure"], float(abs(m.Sr(x, st2)[0] - m.Sr(x, mk(1))[0])))
        # p_cap, chi
        Sg = np.linspace(0.0, 1.0, 1001)
        for b in ("drying", "wetting"):
            out = m.evaluate(Sg, 0.41, mk(Sg.size, b))
            worst["p_ends"] = max(worst["p_ends"], float(abs(out["p_cap"][0])), float(abs(out["p_cap"][-1])))
            worst["chi_range"] = max(worst["chi_range"], float(np.max(out["chi"] - 1.0)), float(np.max(-out["chi"])))
        # derivatives against central differences
        sp = np.geomspace(500.0, 5000.0, 50)
        st = _walk(m, mk(sp.size), [10.0, 6000.0, 1500.0])
        h = 1e-6 * sp
        fd = (m.Sr(sp + h, st) - m.Sr(sp - h, st)) / (2 * h)
        worst["deriv"] = max(worst["deriv"], float(np.max(np.abs(m.dSr_ds(sp, st) - fd)) / np.max(np.abs(fd))))
    ctx.metric("max_increase_of_Sr_along_suction", worst["monotone"], tol=1e-12)
    ctx.metric("min_capacity_-dSr_ds", worst["capacity_min"], unit="1/Pa")
    ctx.check("capacity_positive", worst["capacity_min"] > 0)
    ctx.metric("max_wetting_above_drying", worst["order"], tol=1e-12)
    ctx.metric("max_scanning_outside_loop", worst["inside"], tol=1e-12)
    ctx.metric("loop_closure_error_Sr", worst["closure"], tol=1e-9)
    ctx.metric("max_abs_p_cap_at_Sr_0_1", worst["p_ends"], unit="Pa", tol=1e-12)
    ctx.metric("max_chi_outside_0_1", worst["chi_range"], tol=0.0)
    ctx.metric("dSr_ds_vs_fd_rel", worst["deriv"], tol=1e-5)
    ctx.note(f"{n_models} random production-size ensembles (5 members, K = 4), dense grid of {dense} suctions")


def speed(ctx) -> None:
    import time

    import numpy as np
    import torch

    from surrogate.api import load

    dev = str(ctx.device) if str(ctx.device).startswith("cuda") else "cpu"
    if dev == "cpu":
        torch.set_num_threads(1)  # one thread: the shared CI cores make two threads slower and erratic
    n = int(ctx.options.get("points") or (20_000 if ctx.size == "ci" else 1_000_000))
    path = ctx.options.get("model") or ""
    m = load(path, D50=D50, gamma=GAMMA, device=dev) if path else _random_model(0)
    if not path:
        m.to(dev)
    rng = np.random.default_rng(0)
    st = m.initial_state(n, "drying", 0.41, 22.0, 38.0)
    st = m.update(rng.uniform(500, 8000, n), st)
    st = m.update(rng.uniform(100, 500, n), st)  # a reversal everywhere: wetting scans
    s = rng.uniform(150, 3000, n)
    Sr = np.clip(m.Sr(s, st), 0, 1)

    def timed(fn, reps):
        """Best of ``reps`` timed calls after one warm-up (the machine is shared: the best is the least disturbed)."""
        fn()
        best = float("inf")
        for _ in range(reps):
            if dev.startswith("cuda"):
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            fn()
            if dev.startswith("cuda"):
                torch.cuda.synchronize()
            best = min(best, time.perf_counter() - t0)
        return best

    from surrogate.baselines import HysteresisScaling, HysteresisState, VanGenuchten

    # the van Genuchten baseline of the same passes (thesis fit, REFERENCE.md section 7), numpy, same points
    vg = VanGenuchten(alpha=2.7e-4, n=7.0, m=1.23, S_res=0.05)
    Sr_vg = vg.Sr(s)

    def vg_full():
        sv, dsv = vg.suction_and_dsuction_dSr(Sr_vg)
        return sv, dsv, Sr_vg * sv, sv + Sr_vg * dsv, Sr_vg  # suction, ds/dSr, p_cap = S_r s and d/dSr, chi = S_r

    ks = HysteresisScaling(vg, VanGenuchten(alpha=5.4e-4, n=7.0, m=1.23, S_res=0.05))
    kst = HysteresisState.initial(n)
    for s_step in (rng.uniform(500, 8000, n), rng.uniform(100, 500, n)):  # the surrogate's history: wetting scans
        kst = ks.update(s_step, kst)

    def cold():
        st.__dict__.pop("_fused_cache", None)  # a state seen for the first time: its scanning constants computed
        return m.Sr_and_dSr_ds(s, st)

    reps = 3 if ctx.size == "ci" else 5
    t_vg = timed(lambda: vg.Sr_and_dSr_ds(s), reps)
    t_vgf = timed(vg_full, reps)
    t_ks = timed(lambda: ks.Sr_and_dSr_ds(s, kst), reps)
    t_ret = timed(lambda: m.Sr_and_dSr_ds(s, st), reps)
    t_cold = timed(cold, reps)
    t_two = timed(lambda: (m.Sr(s, st), m.dSr_ds(s, st)), reps)
    t_upd = timed(lambda: m.update(s, st), reps)
    t_all = timed(lambda: m.evaluate(Sr, None, st), max(1, reps - 1))
    fast = m.fast
    m.fast = False  # the reference batched path (surrogate.model's readable functions), same points, same run
    t_ref_ret = timed(lambda: m.Sr_and_dSr_ds(s, st), 1)
    t_ref_all = timed(lambda: m.evaluate(Sr, None, st), 1)
    m.fast = fast
    ctx.metric("retention_evals_per_s", n / t_ret, unit="1/s")
    ctx.metric("retention_cold_evals_per_s", n / t_cold, unit="1/s")
    ctx.metric("retention_two_calls_evals_per_s", n / t_two, unit="1/s")
    ctx.metric("update_evals_per_s", n / t_upd, unit="1/s")
    ctx.metric("full_evaluate_evals_per_s", n / t_all, unit="1/s")
    ctx.metric("vg_retention_evals_per_s", n / t_vg, unit="1/s")
    ctx.metric("vg_full_evals_per_s", n / t_vgf, unit="1/s")
    ctx.metric("scaling_retention_evals_per_s", n / t_ks, unit="1/s")
    ctx.metric("retention_ratio_to_vg", t_ret / t_vg)
    ctx.metric("retention_cold_ratio_to_vg", t_cold / t_vg)
    ctx.metric("full_ratio_to_vg", t_all / t_vgf)
    ctx.metric("reference_retention_evals_per_s", n / t_ref_ret, unit="1/s")
    ctx.metric("reference_full_evaluate_evals_per_s", n / t_ref_all, unit="1/s")
    ctx.metric("points", n)
    ctx.metric("members", len(m.members))
    ctx.note(f"torch {torch.__version__} on {dev} ({torch.get_num_threads()} threads); {'trained model ' + path if path else 'untrained ensemble'}; "
             "best of the repeats; retention = Sr_and_dSr_ds (one pass, the state's scanning constants cached on the "
             "state as in the Newton iterations of an FE step); cold = the same on a state seen for the first time; "
             "two calls = Sr then dSr_ds; full = suction, p_cap, chi with d/dSr, spreads, OOD; "
             "ratios = surrogate time per point / van Genuchten time per point (vg: Sr_and_dSr_ds; vg full: suction "
             "and ds/dSr in one pass, p_cap = S_r s, chi = S_r); scaling = Kool-Parker hysteresis on the same points; "
             "reference = the readable batched path (Surrogate.fast = False)")
