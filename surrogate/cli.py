"""``rev2dike surrogate`` sub-commands: train, evaluate, card (heavy imports inside the handlers)."""

from __future__ import annotations

from rev2dike.cli import Parser


def register(p) -> None:
    sub = p.add_subparsers(dest="surrogate_command", metavar="SUBCOMMAND", parser_class=Parser)
    t = sub.add_parser("train", help="train the hysteretic surrogate on a dataset",
                       description="Train the ensemble on a rev_sim dataset (split by case, seeded, early "
                                   "stopping). Writes MODEL.pt, MODEL.card.json and the report (MODEL.loss.png, "
                                   ".parity.png, .loops.png, .report.json) next to it.")
    t.add_argument("dataset", help="dataset (HDF5, rev_sim.dataset schema)")
    t.add_argument("--out", required=True, help="model file (.pt); the card and report go next to it")
    t.add_argument("--members", type=int, default=5, help="ensemble members (default 5)")
    t.add_argument("--families", type=int, default=4, help="pore families K of the retention mixture (default 4)")
    t.add_argument("--width", type=int, default=32, help="hidden width of the retention net (default 32)")
    t.add_argument("--head-width", type=int, default=48, help="hidden width of the p_cap/chi head (default 48)")
    t.add_argument("--epochs", type=int, default=1500, help="maximum epochs per stage (default 1500)")
    t.add_argument("--patience", type=int, default=200, help="early-stopping patience in epochs (default 200)")
    t.add_argument("--lr", type=float, default=5e-3, help="Adam learning rate (default 5e-3)")
    t.add_argument("--suction-weight", type=float, default=1e-3, metavar="W",
                   help="weight w_x of the first-order suction error in the retention loss (default 1e-3)")
    t.add_argument("--seed", type=int, default=0, help="seed of the split and the members (default 0)")
    t.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: the tensors are small)")
    t.add_argument("--split", choices=("auto", "case", "segment"), default="auto",
                   help="held-out split: whole cases, or each case's last leg (segment); auto: case from 5 cases on")
    t.add_argument("--report-dir", metavar="DIR", help="write the training report (PNG, JSON) here instead of next "
                                                         "to the model")
    t.add_argument("--no-strength", action="store_true",
                   help="skip the strength head (trained by default when the dataset holds triaxial records)")
    t.add_argument("--strength-epochs", type=int, default=1500, metavar="N", help="epochs of the strength head (default 1500)")
    t.add_argument("--triaxial", metavar="FILE", help="dataset holding the triaxial records of the strength head "
                                                      "(default: DATASET itself)")
    t.add_argument("--all-states", action="store_true",
                   help="train on every recorded state, also those not at rest (default: the states at rest only; "
                        "the dataset's at_rest field, docs/dataset.md)")
    t.set_defaults(func=_train)
    e = sub.add_parser("evaluate", help="held-out errors of the surrogate and the baselines",
                       description="Errors (dimensionless RMSE) of the surrogate and of the van Genuchten and "
                                   "hysteresis-scaling baselines on the cases the model was not trained on, in the "
                                   "common output contract. Exit 0 when the surrogate beats every baseline.")
    e.add_argument("model", help="model file (.pt) with its .card.json")
    e.add_argument("dataset", help="dataset (HDF5)")
    e.add_argument("--json", metavar="FILE", help="write the result (common output contract)")
    e.add_argument("--record", action="store_true",
                   help="upsert the row in docs/validation.md and write the parity plot to docs/figures/")
    e.set_defaults(func=_evaluate)
    v = sub.add_parser("cv", help="leave-one-case-out errors of the surrogate and the baselines",
                       description="Leave-one-case-out cross-validation: one model per case, trained on the other "
                                   "cases and scored on it; pooled dimensionless RMSE of the surrogate and the "
                                   "baselines (common output contract, case surrogate-cv). For datasets with few "
                                   "cases, where one held-out split rests on one or two cases.")
    v.add_argument("dataset", help="dataset (HDF5)")
    v.add_argument("--out", metavar="DIR", default="results/surrogate-cv", help="folder of the fold models")
    v.add_argument("--members", type=int, default=1, help="ensemble members per fold (default 1)")
    v.add_argument("--epochs", type=int, default=1500, help="maximum epochs per stage (default 1500)")
    v.add_argument("--patience", type=int, default=200, help="early-stopping patience (default 200)")
    v.add_argument("--seed", type=int, default=0, help="seed of the members (default 0)")
    v.add_argument("--suction-weight", type=float, default=1e-3, metavar="W", help="as for train (default 1e-3)")
    v.add_argument("--json", metavar="FILE", help="write the result (common output contract)")
    v.add_argument("--record", action="store_true", help="upsert the row in docs/validation.md")
    v.set_defaults(func=_cv)
    c = sub.add_parser("card", help="print a model's card (checked against its weights)")
    c.add_argument("model")
    c.set_defaults(func=_card)


def _train(args) -> int:
    from surrogate.train import train

    m = train(args.dataset, args.out, members=args.members, K=args.families, width=args.width,
              head_width=args.head_width, epochs=args.epochs, patience=args.patience, lr=args.lr, seed=args.seed,
              threads=args.threads, split=args.split, strength=not args.no_strength,
              strength_epochs=args.strength_epochs, report_dir=args.report_dir, triaxial=args.triaxial,
              suction_weight=args.suction_weight, all_states=args.all_states)
    met = m.card["metrics"]
    print(f"wrote {args.out} ({m.card['training']['wall_s']:.1f} s); held-out cases {', '.join(met['held_out_cases'])}")
    for k, v in met.items():
        if k.endswith("_rmse"):
            print(f"  {k:32s} {v:.4g}")
    if "strength" in m.card:
        print(f"  strength head: {m.card['strength']['summary']}")
    return 0


def _evaluate(args) -> int:
    from surrogate.evaluate import run_evaluate

    cmd = f"rev2dike surrogate evaluate {args.model} {args.dataset}" + (f" --json {args.json}" if args.json else "")
    r = run_evaluate(args.model, args.dataset, args.json, record=args.record, command=cmd)
    return 0 if r.passed else 1


def _cv(args) -> int:
    import time
    from pathlib import Path

    from rev2dike.contract import CaseResult, Metric, format_table, record_row
    from rev2dike.provenance import code_version, device_name
    from surrogate.train import cross_validate

    t0 = time.perf_counter()
    r = cross_validate(args.dataset, args.out, members=args.members, epochs=args.epochs, patience=args.patience,
                       seed=args.seed, suction_weight=args.suction_weight)
    P = r["pooled"]
    checks = {}
    for tgt in ("Sr", "suction", "p_cap"):
        for b in ("vg", "scaling"):
            checks[f"surrogate_beats_{b}_{tgt}"] = P[f"surrogate_{tgt}_rmse"] < P[f"baseline_{b}_{tgt}_rmse"]
    checks["surrogate_beats_bishop_chi"] = P["surrogate_chi_rmse"] < P["baseline_bishop_chi_rmse"]
    res = CaseResult(case="surrogate-cv", passed=all(checks.values()), device=device_name("cpu"),
                     wall_s=time.perf_counter() - t0, code_version=code_version(),
                     metrics={k: Metric(float(v), unit="-") for k, v in P.items()}, checks=checks,
                     size=f"loco on {Path(args.dataset).name}, {args.members} member(s)",
                     notes=[f"{len(r['folds'])} folds: " + "; ".join(
                         f"{f['test']}: S_r {f['metrics']['surrogate_Sr_rmse']:.3g}" for f in r["folds"])])
    print(format_table([res]))
    if args.json:
        res.write_json(args.json)
    if args.record:
        cmd = f"rev2dike surrogate cv {args.dataset} --members {args.members}" + (
            f" --json {args.json}" if args.json else "")
        print(f"recorded in {record_row('validate', res, cmd)}")
    return 0 if res.passed else 1


def _card(args) -> int:
    import json

    from surrogate.api import load

    m = load(args.model)
    card = dict(m.card)
    card["training"] = {k: v for k, v in card.get("training", {}).items() if k != "history"}
    print(json.dumps(card, indent=2))
    return 0
