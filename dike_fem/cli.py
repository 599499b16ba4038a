"""``rev2dike dike`` sub-commands: ``analyze`` (seepage + stability along a scenario) and ``mesh``."""

from __future__ import annotations

from rev2dike.cli import Parser


def register(p) -> None:
    sub = p.add_subparsers(dest="dike_command", metavar="SUBCOMMAND", parser_class=Parser)
    a = sub.add_parser("analyze", help="transient seepage + stability (FoS over time) of a dike",
                       description="Run a dike analysis file (TOML): mesh, Richards seepage along the hydraulic "
                                   "scenario, factor of safety by strength reduction at the chosen times; writes "
                                   "fields (XDMF), plots, summary.json and report.md. Works under mpiexec -n N.")
    a.add_argument("file", help="dike analysis file (TOML), e.g. examples/dike-demo.toml")
    a.add_argument("--out", metavar="DIR", default=None, help="output folder (default: output.dir of the file)")
    a.add_argument("--check", action="store_true", help="only validate the file (no compute)")
    a.add_argument("--json", action="store_true",
                   help="print the FoS over time as JSON on stdout (instead of the closing summary lines)")
    a.add_argument("--refine", type=int, metavar="N", default=None,
                   help="at most N extra FoS times around the minimum after the requested ones (default "
                        f"{_refine_default()}; 0: the requested times only)")
    a.set_defaults(func=_analyze)
    m = sub.add_parser("mesh", help="build the gmsh mesh of a dike file (or the demo) and write .msh",
                       description="Build the parametric cross-section of a dike analysis file and write it.")
    m.add_argument("file", help="dike analysis file (TOML)")
    m.add_argument("-o", "--output", default="meshes/dike-demo.msh", help="the .msh file to write")
    m.set_defaults(func=_mesh)


def _refine_default() -> int:
    from .stability import REFINE_DEFAULT   # (light: the parser must not import dolfinx)

    return REFINE_DEFAULT


def _analyze(args) -> int:
    import json

    from .spec import check_model_file, load

    spec = load(args.file)
    if args.check:
        check_model_file(spec)   # the model file a material uses: a real model that belongs to its card
        print(f"{args.file}: valid ({len(spec.materials)} materials, {len(spec.times)} stability times)")
        return 0
    from pathlib import Path

    from mpi4py import MPI

    from rev2dike.progress import log_file

    from .analysis import run_analysis

    out = Path(args.out) if args.out else spec.out_dir
    if MPI.COMM_WORLD.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    with log_file(out / "log.txt"):
        summary = run_analysis(spec, out_dir=out, refine=args.refine)
    if MPI.COMM_WORLD.rank == 0:
        if args.json:
            rows = [{k: _round(r.get(k)) for k in ("t", "water_level", "rain", "fos", "F_lo", "F_hi", "refined")}
                    | {f"fos_{x}": _round(r.get(f"fos_{x}")) for x in summary.get("slopes", [])}
                    for r in summary["fos"]]
            print(json.dumps({"name": summary["name"], "fos_min": {k: _round(v) for k, v in summary["fos_min"].items()},
                              "fos": rows, "out": str(out), "wall_s": round(summary["wall_s"], 1)}, indent=1))
        else:
            m = summary["fos_min"]
            sp = summary["seepage"]
            print(f"minimum FoS {m['fos']:.3f} [{m['F_lo']:.3f}, {m['F_hi']:.3f}] at t = {m['t'] / 3600:.2f} h "
                  f"(water level {m['water_level']:.2f} m{'; a time added by the refinement' if m.get('refined') else ''})"
                  f"; seepage {sp['steps']} steps, {sp['dt_cuts']} time-step cuts; {summary['wall_s']:.0f} s")
            print(f"wrote {out}/: report.md, summary.json, log.txt, *.png, fields.xdmf")
    return 0


def _round(v, digits: int = 6):
    """Floats to 6 significant digits for the JSON on stdout (summary.json keeps full precision)."""
    if isinstance(v, float):
        import math

        return float(f"{v:.{digits}g}") if math.isfinite(v) else None
    return v


def _mesh(args) -> int:
    from mpi4py import MPI

    from .geometry import build_dike, mesh_from_builder
    from .spec import load

    spec = load(args.file)
    if spec.geometry is None:
        from rev2dike.errors import InputError

        raise InputError("geometry", "mesh = FILE", "a parametric geometry to mesh")
    b = mesh_from_builder(build_dike, spec.geometry, MPI.COMM_WORLD, msh_path=args.output)
    if MPI.COMM_WORLD.rank == 0:
        print(f"wrote {args.output}: {b.num_cells_global} cells")
    return 0
