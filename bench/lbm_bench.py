"""``bench lbm`` at any lattice size and for either kernel, writing the same JSON contract as the CLI.

    python bench/lbm_bench.py --device cuda --size 350 --kernel aa --phase-lattice D3Q19 --json results/lbm.json
    python bench/lbm_bench.py --device cuda --size 256 --storage float16 --json results/lbm_f16.json

The CLI case ``rev2dike bench lbm`` offers the sizes its registration declares (``rev_sim/lbm/cases.py``) and picks
the kernel from ``REV2DIKE_LBM_KERNEL``; this script takes any ``--size N`` (an N^3 box) and ``--kernel``, so the
GPU session can run 350^3 (the thesis REV) with both kernels. ``--storage float16`` stores the populations in half
precision (``REV2DIKE_LBM_STORAGE``; the bytes per node per step, memory per node and largest cube are then
counted with 2 B per population, ``rev_sim.lbm.codegen.traffic``). Record its JSON with
``scripts/record_results.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from rev2dike.contract import format_table, run_case
    from rev2dike.provenance import resolve_device
    from rev2dike.registry import cases_of
    from rev_sim.lbm.codegen import KERNELS, STORAGES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--size", default="ci", help="ci, paper or an integer N (N^3 lattice)")
    ap.add_argument("--kernel", choices=KERNELS, default="aa")
    ap.add_argument("--phase-lattice", default="D3Q7", choices=("D3Q7", "D3Q19"))
    ap.add_argument("--steps", type=int, default=0, help="timed steps (0: 20 on cpu, 200 on cuda)")
    ap.add_argument("--storage", choices=STORAGES, default="float32",
                    help="population storage (float16: half precision, arithmetic in float32)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    if a.size not in ("ci", "paper") and not (a.size.isdigit() and int(a.size) >= 16):
        ap.error("--size: ci, paper or an integer >= 16")
    case = cases_of("bench")["lbm"]
    import os

    os.environ["REV2DIKE_LBM_STORAGE"] = a.storage  # read by PhaseFieldLBM (its params keep the default)
    res = run_case(case, a.size, resolve_device(a.device), Path("results/bench/lbm"),
                   {"phase_lattice": a.phase_lattice, "steps": a.steps, "kernel": a.kernel,
                    **({"storage": a.storage} if a.storage != "float32" else {})})  # named in the recorded row
    print(format_table([res]))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res.to_dict(), indent=2) + "\n")
    return 0 if res.passed else 1


if __name__ == "__main__":
    sys.exit(main())
