"""Device memory of the phase-field LBM: bytes per lattice node, the largest cube that fits, and the check
:class:`rev_sim.lbm.solver.PhaseFieldLBM` runs *before* allocating anything.

Counted from the arrays the solver allocates (:meth:`PhaseFieldLBM.__init__`, :meth:`set_solids`), all float32 /
int32 / vec3 (12 B):

==================  =========================================  ===========================
array               per node                                   reference / aa
==================  =========================================  ===========================
f                   19 x b B per copy                          2 copies / 1 copy
g                   Q_g x b B per copy (Q_g = 7 or 19)         2 copies / 1 copy
                    (float16: Q_g + 1 slots, g_0 high + low)
phi, p, rho         3 x 4 B                                    both
u, phiu             2 x 12 B                                   both
solid, static mask  2 x 4 B (int32 ids)                        both
boundary list       28 B (node 12, normal 12, h 4) x capacity  ``boundary_fraction`` x 1.2
diagnostics         32 B per (x, y) column                     32 / nz per node
refill transient    clone of solid 4 + f^eq 19 b + g^eq b Q_g  while ``set_solids(refill=True)`` runs
                    + phiu 12 (float16: at least the float32
                    copy 4 Q_g of ``populations_float32("g")``)
==================  =========================================  ===========================

``b`` is the bytes per stored population: 4 for ``storage="float32"``, 2 for ``"float16"``
(:data:`rev_sim.lbm.codegen.STORAGE_BYTES`). With float16 ``set_solids(conserve_water=True)`` decodes g
into a float32 copy while :func:`rev_sim.lbm.phase_shift.restore_volume` runs (after the refill arrays are freed), so the
transient is the larger of the two.

``boundary_fraction`` is the fraction of nodes that are solid nodes with a fluid neighbour (the wetting list);
0.3 bounds a dense REV of grains of radius >= 6 lu (a sphere of radius r has ~4 pi r^2 boundary nodes against
(4/3) pi r^3 nodes: 3/r of its nodes, times the solid fraction 0.6).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from rev2dike.errors import InputError, require

BOUNDARY_BYTES = 12 + 12 + 4   # vec3i node + vec3 normal + float32 h (rev_sim.lbm.kernels.collect_boundary)
COLUMN_BYTES = 8 + 4 + 4 + 4 + 4 + 8   # diagnostics: vol f64, umax, nbad, lo, hi, ke f64 per (x, y) column
RESERVE = 256 << 20            # CUDA context, Warp module images and small arrays (centres, radii, counts)
DEFAULT_BOUNDARY_FRACTION = 0.3


@dataclass(frozen=True)
class NodeBytes:
    """Bytes per lattice node of one configuration, by item."""

    populations: int
    fields: int
    masks: int
    boundary: float
    refill_transient: int

    @property
    def steady(self) -> float:
        return self.populations + self.fields + self.masks + self.boundary

    @property
    def peak(self) -> float:
        return self.steady + self.refill_transient

    def as_dict(self) -> dict[str, float]:
        return {"populations": self.populations, "fields": self.fields, "masks": self.masks,
                "boundary": self.boundary, "steady": self.steady, "refill_transient": self.refill_transient,
                "peak": self.peak}


def _qg(phase_lattice: str) -> int:
    require(phase_lattice in ("D3Q7", "D3Q19"), "lbm.phase_lattice", phase_lattice, "D3Q7 or D3Q19")
    return 7 if phase_lattice == "D3Q7" else 19


def _pop_bytes(storage: str) -> int:
    from rev_sim.lbm.codegen import STORAGE_BYTES

    require(storage in STORAGE_BYTES, "lbm.storage", storage, "one of " + ", ".join(STORAGE_BYTES))
    return STORAGE_BYTES[storage]


def node_bytes(phase_lattice: str = "D3Q7", kernel: str = "aa",
               boundary_fraction: float = DEFAULT_BOUNDARY_FRACTION, storage: str = "float32") -> NodeBytes:
    """Bytes per lattice node for ``phase_lattice`` (D3Q7 | D3Q19), ``kernel`` (``aa``: one copy of the
    populations, ``reference``: two) and population ``storage`` (float32 | float16)."""
    require(kernel in ("aa", "reference"), "lbm.kernel", kernel, "aa or reference")
    b = _pop_bytes(storage)
    require(0.0 <= boundary_fraction <= 1.0, "lbm.boundary_fraction", boundary_fraction, "a fraction in [0, 1]")
    qg = _qg(phase_lattice)
    copies = 1 if kernel == "aa" else 2
    refill = 4 + b * 19 + b * (qg + (0 if b == 4 else 1)) + 12
    if b != 4:  # populations_float32("g") (set_solids(conserve_water=True)): a float32 copy of g
        refill = max(refill, 4 * qg)
    sg = qg + (0 if b == 4 else 1)  # float16: the low half of g_0 (rev_sim.lbm.codegen._Store)
    return NodeBytes(populations=copies * b * (19 + sg), fields=3 * 4 + 2 * 12, masks=2 * 4,
                     boundary=1.2 * BOUNDARY_BYTES * boundary_fraction, refill_transient=refill)


def lattice_bytes(shape, phase_lattice: str = "D3Q7", kernel: str = "aa", refill: bool = True,
                  boundary_fraction: float = DEFAULT_BOUNDARY_FRACTION, storage: str = "float32") -> int:
    """Device bytes a lattice of ``shape`` needs (peak including the refill transient when ``refill``)."""
    nx, ny, nz = (int(s) for s in shape)
    nb = node_bytes(phase_lattice, kernel, boundary_fraction, storage)
    per = nb.peak if refill else nb.steady
    return int(math.ceil(nx * ny * nz * per + nx * ny * COLUMN_BYTES + RESERVE))


def device_memory(device: str) -> tuple[int, int]:
    """(free, total) bytes of a Warp device; for ``cpu`` the host's available and total memory."""
    if str(device).startswith("cpu"):
        try:
            info = {}
            with open("/proc/meminfo") as fh:
                for line in fh:
                    k, v = line.split(":", 1)
                    info[k] = int(v.split()[0]) * 1024
            return info.get("MemAvailable", info["MemFree"]), info["MemTotal"]
        except (OSError, KeyError, ValueError):  # pragma: no cover - non-Linux host
            total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
            return total, total
    import warp as wp

    d = wp.get_device(device)
    return int(d.free_memory), int(d.total_memory)


def largest_cube(device_bytes: float, phase_lattice: str = "D3Q7", kernel: str = "aa", refill: bool = True,
                 boundary_fraction: float = DEFAULT_BOUNDARY_FRACTION, storage: str = "float32") -> int:
    """The largest n such that an n^3 lattice fits in ``device_bytes``."""
    require(device_bytes > RESERVE, "lbm.device_bytes", device_bytes, f"more than {RESERVE} B")
    nb = node_bytes(phase_lattice, kernel, boundary_fraction, storage)
    per = nb.peak if refill else nb.steady
    n = int(((device_bytes - RESERVE) / per) ** (1.0 / 3.0)) + 2
    while n > 3 and lattice_bytes((n, n, n), phase_lattice, kernel, refill, boundary_fraction,
                                  storage) > device_bytes:
        n -= 1
    return n


def check_fits(shape, phase_lattice: str, device: str, kernel: str = "aa", refill: bool = True,
               boundary_fraction: float = DEFAULT_BOUNDARY_FRACTION, available: int | None = None,
               storage: str = "float32") -> int:
    """Raise :class:`InputError` (naming the lattice, the bytes needed and available) when ``shape`` will not fit
    the free memory of ``device``; return the bytes needed. ``available`` overrides the device query (tests)."""
    need = lattice_bytes(shape, phase_lattice, kernel, refill, boundary_fraction, storage)
    if available is None:
        available, total = device_memory(device)
    else:
        total = available
    if need > available:
        n = (largest_cube(available, phase_lattice, kernel, refill, boundary_fraction, storage)
             if available > RESERVE else 0)
        raise InputError("lbm.shape", tuple(int(s) for s in shape),
                         f"a lattice that fits the {available / 1e9:.3g} GB free on {device}",
                         f"{'x'.join(str(int(s)) for s in shape)} {phase_lattice} kernel={kernel} needs "
                         f"{need / 1e9:.3g} GB "
                         f"({node_bytes(phase_lattice, kernel, boundary_fraction, storage).peak:.0f} "
                         f"B/node with storage={storage}, incl. the set_solids refill transient); "
                         f"largest cube here ~{n}^3; "
                         f"kernel='aa' keeps one copy of the populations, storage='float16' halves them")
    return need


def table(device_bytes: float = 80e9) -> list[dict]:
    """Bytes per node and the largest cube on a card of ``device_bytes`` for every configuration (docs)."""
    rows = []
    for st in ("float32", "float16"):
        for ph in ("D3Q7", "D3Q19"):
            for k in ("reference", "aa"):
                nb = node_bytes(ph, k, storage=st)
                rows.append({"phase_lattice": ph, "kernel": k, "storage": st, **nb.as_dict(),
                             "largest_cube": largest_cube(device_bytes, ph, k, storage=st),
                             "largest_cube_no_refill": largest_cube(device_bytes, ph, k, refill=False, storage=st)})
    return rows
