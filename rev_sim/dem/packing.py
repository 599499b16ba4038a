"""Packing generation (thesis section 5.3.1): a random non-overlapping cloud from a size distribution, isotropic
compression by six servo-controlled walls to a target confinement, unloading to zero; porosity, coordination
number, D50 and Cu of the result. Reproducible with a seed (numpy ``default_rng``; the DEM is deterministic
on ``cpu``; on ``cuda`` float atomics make the sums order-dependent at round-off level).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rev2dike.errors import InputError, require
from rev_sim.dem.params import Domain, Material


@dataclass(frozen=True)
class SizeDistribution:
    """Grain diameters: ``uniform(d_min, d_max)`` (uniform by number, as YADE's makeCloud) or ``sieve(D, passing)``
    (a grading curve: percent passing by mass at sieve sizes D, interpolated linearly in log D)."""

    kind: str
    d_min: float
    d_max: float
    sieve_d: tuple = ()
    sieve_pass: tuple = ()

    @classmethod
    def uniform(cls, d_min: float, d_max: float) -> "SizeDistribution":
        require(math.isfinite(d_min) and d_min > 0, "packing.d_min", d_min, "a diameter > 0 (m)")
        require(math.isfinite(d_max) and d_max >= d_min, "packing.d_max", d_max, f"a diameter >= d_min = {d_min}")
        return cls("uniform", float(d_min), float(d_max))

    @classmethod
    def sieve(cls, diameters, passing_percent) -> "SizeDistribution":
        d = np.asarray(diameters, float)
        p = np.asarray(passing_percent, float)
        require(d.ndim == 1 and d.size >= 2 and d.shape == p.shape, "packing.sieve", (d.shape, p.shape),
                "two 1-D arrays of the same length >= 2 (sieve sizes in m, percent passing)")
        require(bool(np.all(d > 0) and np.all(np.diff(d) > 0)), "packing.sieve.diameters", d.tolist(),
                "increasing sizes > 0 (m)")
        require(bool(np.all(np.diff(p) >= 0) and p[0] >= 0 and p[-1] <= 100 and p[-1] > p[0]),
                "packing.sieve.passing", p.tolist(), "non-decreasing percentages in [0, 100], last > first")
        # the curve is renormalised to [0, 100] between the first and last sieve
        return cls("sieve", float(d[0]), float(d[-1]), tuple(d.tolist()), tuple(p.tolist()))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n diameters (m)."""
        require(int(n) >= 1, "packing.n", n, "an integer >= 1")
        if self.kind == "uniform":
            return rng.uniform(self.d_min, self.d_max, int(n))
        # number density from the mass fractions: dN ~ dM / D^3, sampled by inverse CDF on a fine log grid
        d = np.asarray(self.sieve_d)
        p = (np.asarray(self.sieve_pass) - self.sieve_pass[0]) / (self.sieve_pass[-1] - self.sieve_pass[0])
        grid = np.geomspace(d[0], d[-1], 4001)
        mass_cdf = np.interp(np.log(grid), np.log(d), p)
        dm = np.diff(mass_cdf)
        mid = np.sqrt(grid[1:] * grid[:-1])
        dn = dm / mid ** 3
        cdf = np.concatenate([[0.0], np.cumsum(dn)])
        cdf /= cdf[-1]
        u = rng.uniform(0.0, 1.0, int(n))
        return np.exp(np.interp(u, cdf, np.log(grid)))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "d_min": self.d_min, "d_max": self.d_max, "sieve_d": list(self.sieve_d),
                "sieve_pass": list(self.sieve_pass)}


def grading(diameters) -> dict:
    """Mass-based grading of a sample: D10, D30, D50, D60 (m), Cu = D60/D10, Cc = D30^2/(D10 D60)."""
    d = np.sort(np.asarray(diameters, float))
    m = d ** 3
    c = np.cumsum(m) / m.sum()
    # percent passing at size d[k] counts grains up to and including k; interpolate between grains
    q = lambda f: float(np.interp(f, c, d))  # noqa: E731
    d10, d30, d50, d60 = q(0.10), q(0.30), q(0.50), q(0.60)
    return {"D10": d10, "D30": d30, "D50": d50, "D60": d60, "Cu": d60 / d10, "Cc": d30 ** 2 / (d10 * d60)}


def cloud_box(diameters, solid_fraction: float = 0.2, aspect=(1.0, 1.0, 1.0)):
    """(lo, hi) of a box with the given solid fraction for these grains, side ratios ``aspect``, centred at 0."""
    require(0 < solid_fraction < 0.35, "packing.cloud_solid_fraction", solid_fraction,
            "a solid fraction in (0, 0.35) (random sequential addition jams near 0.38)")
    a = np.asarray(aspect, float)
    vs = float(np.sum(math.pi / 6 * np.asarray(diameters) ** 3))
    V = vs / solid_fraction
    s = (V / np.prod(a)) ** (1 / 3)
    L = a * s
    return -L / 2, L / 2


def random_cloud(diameters, lo, hi, rng: np.random.Generator, max_tries: int = 1000,
                 periodic: bool = False) -> np.ndarray:
    """Random sequential addition of non-overlapping spheres in the box [lo, hi] (largest first); centres (N, 3).

    ``periodic``: the box is a periodic cell (overlaps checked through the faces, centres anywhere in it).
    Raises InputError when a grain cannot be placed in ``max_tries`` attempts (box too small / too dense)."""
    d = np.asarray(diameters, float)
    r = d / 2
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    L = hi - lo
    require(bool(np.all(L > (2 if periodic else 1) * d.max())), "packing.box", (lo.tolist(), hi.tolist()),
            f"a box larger than {'twice ' if periodic else ''}the largest grain ({d.max():.4g} m)")
    order = np.argsort(-d, kind="stable")
    dims = np.maximum(1, (L // d.max()).astype(int))
    hcell = L / dims
    cells: dict[tuple, list[int]] = {}
    pos = np.zeros((d.size, 3))
    offsets = [(a, b, e) for a in (-1, 0, 1) for b in (-1, 0, 1) for e in (-1, 0, 1)]
    for i in order:
        ri = r[i]
        for _ in range(max_tries):
            p = rng.uniform(lo, hi) if periodic else rng.uniform(lo + ri, hi - ri)
            c = np.minimum(((p - lo) // hcell).astype(int), dims - 1)
            keys = {tuple(np.mod(c + o, dims)) if periodic else tuple(c + o) for o in offsets}
            nb = [j for k in keys for j in cells.get(k, ())]
            if nb:
                nb = np.asarray(nb)
                dd = pos[nb] - p
                if periodic:
                    dd -= L * np.round(dd / L)
                if np.any(np.sum(dd ** 2, axis=1) < (r[nb] + ri) ** 2):
                    continue
            pos[i] = p
            cells.setdefault(tuple(c), []).append(int(i))
            break
        else:
            raise InputError("packing.cloud", f"grain {int(i)} not placed after {max_tries} tries",
                             "a looser cloud (lower cloud_solid_fraction or a larger box)")
    return pos


def spatial_order(positions, h: float) -> np.ndarray:
    """A permutation that orders grains by cells of size h (x slowest, z fastest): neighbours get nearby ids,
    which keeps the contact kernels' memory accesses local (large N, GPU)."""
    x = np.asarray(positions, float)
    c = np.floor((x - x.min(0)) / h).astype(np.int64)
    return np.lexsort((c[:, 2], c[:, 1], c[:, 0]))


def lattice_cloud(diameters, lo, hi, rng: np.random.Generator) -> np.ndarray:
    """A fast random non-overlapping cloud: grains on randomly chosen sites of a cubic lattice of pitch >= D_max
    filling [lo, hi], each jittered uniformly by up to (pitch - D_i)/2 per axis (so no two grains can touch, also
    through periodic faces). Vectorised; for large N where random sequential addition is slow. Solid fractions up
    to about (pi/6) <D^3> / D_max^3."""
    d = np.asarray(diameters, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    L = hi - lo
    dims = np.floor(L / d.max()).astype(int)
    nsite = int(np.prod(dims))
    require(nsite >= d.size, "packing.cloud", f"{nsite} lattice sites of pitch >= D_max for {d.size} grains",
            "a larger box (lower cloud solid fraction)")
    pitch = L / dims
    sites = np.sort(rng.choice(nsite, size=d.size, replace=False))  # grain ids follow space (memory locality)
    ijk = np.column_stack(np.unravel_index(sites, tuple(dims))).astype(float)
    room = (pitch[None, :] - d[:, None]) / 2
    return lo + (ijk + 0.5) * pitch + rng.uniform(-1.0, 1.0, (d.size, 3)) * room


@dataclass
class Packing:
    """A generated packing (SI): grain radii and centres, the box (wall positions) and its measures."""

    radii: np.ndarray
    positions: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    porosity: float
    coordination: float
    coordination_mech: float
    grading: dict
    seed: int
    material: dict
    info: dict = field(default_factory=dict)
    history: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.radii.size)

    def summary(self) -> dict:
        return {"n": self.n, "porosity": self.porosity, "Z": self.coordination, "Z_mech": self.coordination_mech,
                "D50": self.grading["D50"], "Cu": self.grading["Cu"], "box": (self.hi - self.lo).tolist(),
                "seed": self.seed, **self.info}

    def save(self, path) -> Path:
        """HDF5: /radii, /positions, /lo, /hi, /history/*; attributes porosity, Z, grading, material, info."""
        import h5py

        from rev2dike.provenance import code_version

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w") as f:
            f["radii"] = self.radii
            f["positions"] = self.positions
            f["lo"] = self.lo
            f["hi"] = self.hi
            for k, v in self.history.items():
                f[f"history/{k}"] = np.asarray(v)
            f.attrs["porosity"] = self.porosity
            f.attrs["coordination"] = self.coordination
            f.attrs["coordination_mech"] = self.coordination_mech
            f.attrs["seed"] = self.seed
            f.attrs["grading"] = json.dumps(self.grading)
            f.attrs["material"] = json.dumps(self.material)
            f.attrs["info"] = json.dumps(self.info)
            f.attrs["code_version"] = code_version()
            f.attrs["units"] = "SI (m, kg, s, Pa)"
        return path

    @classmethod
    def load(cls, path) -> "Packing":
        import h5py

        with h5py.File(path, "r") as f:
            hist = {k: f[f"history/{k}"][()] for k in f["history"]} if "history" in f else {}
            return cls(radii=f["radii"][()], positions=f["positions"][()], lo=f["lo"][()], hi=f["hi"][()],
                       porosity=float(f.attrs["porosity"]), coordination=float(f.attrs["coordination"]),
                       coordination_mech=float(f.attrs["coordination_mech"]),
                       grading=json.loads(f.attrs["grading"]), seed=int(f.attrs["seed"]),
                       material=json.loads(f.attrs["material"]), info=json.loads(f.attrs["info"]), history=hist)

    def domain(self) -> Domain:
        return Domain.box(tuple(self.lo), tuple(self.hi))


def isotropic_packing(n: int, dist: SizeDistribution, material: Material | None = None, *, sigma: float = 100e3,
                      unload: bool = True, seed: int = 0, device: str = "cpu", damping: float = 0.2,
                      dt_safety: float = 0.5, cloud_solid_fraction: float = 0.2, aspect=(1.0, 1.0, 1.0),
                      gain: float = 0.05, stress_tol: float = 0.01, unbalanced_tol: float = 0.01,
                      unload_tol: float = 1e-3, max_steps: int = 400_000, check_every: int = 500,
                      compression_friction_deg: float | None = None, wall_friction_deg: float = 0.0,
                      progress: bool = False, cloud: str = "rsa", return_system: bool = False):
    """Generate a packing as in section 5.3.1: cloud -> isotropic compression to ``sigma`` -> unloading to 0.

    ``compression_friction_deg``: friction during compression (None: the material's; lower values give denser
    packings, the usual YADE trick), restored before unloading. ``wall_friction_deg``: friction of the walls
    (default 0: frictionless walls, as in YADE's triaxial setups; frictional walls carry part of the load by
    shear and the sample stress then falls short of the wall stress). ``cloud``: "rsa" (random sequential
    addition, :func:`random_cloud`) or "lattice" (:func:`lattice_cloud`, fast for large N). Returns a :class:`Packing` (and the
    :class:`DEMSystem` when ``return_system``). Raises InstabilityError / InputError as the DEM does; a
    compression that does not converge in ``max_steps`` is recorded in ``info["converged"]`` (False)."""
    from rev_sim.dem import measures
    from rev_sim.dem.servo import Servo
    from rev_sim.dem.system import DEMSystem

    material = material or Material()
    require(math.isfinite(sigma) and sigma > 0, "packing.sigma", sigma, "a confining stress > 0 (Pa)")
    rng = np.random.default_rng(seed)
    d = dist.sample(n, rng)
    lo, hi = cloud_box(d, cloud_solid_fraction, aspect)
    require(cloud in ("rsa", "lattice"), "packing.cloud", cloud, "'rsa' or 'lattice'")
    x = random_cloud(d, lo, hi, rng) if cloud == "rsa" else lattice_cloud(d, lo, hi, rng)
    perm = spatial_order(x, 2 * float(d.max()))
    d, x = d[perm], x[perm]
    from dataclasses import replace

    material = replace(material, wall_friction_deg=float(wall_friction_deg))
    mat_c = material
    if compression_friction_deg is not None:
        mat_c = replace(material, friction_deg=float(compression_friction_deg))
    s = DEMSystem(d / 2, x, mat_c, Domain.box(tuple(lo), tuple(hi)), damping=damping, dt_safety=dt_safety,
                  device=device)
    hist: dict[str, list] = {k: [] for k in ("step", "p_wall", "p_lw", "porosity", "unbalanced", "Z")}

    def rec(sys):
        st = measures.contact_state(sys)
        hist["step"].append(sys.steps)
        hist["p_wall"].append(float(np.nanmean(measures.wall_stress(sys))))
        hist["p_lw"].append(measures.mean_stress(measures.love_weber(sys, True, state=st)))
        hist["porosity"].append(measures.porosity(sys))
        hist["unbalanced"].append(measures.unbalanced_force(sys, st))
        hist["Z"].append(measures.coordination(st, sys.n)[0])

    servo = Servo(s, gain=gain)
    servo.isotropic(sigma)
    n_comp = servo.run_to_target(stress_tol, unbalanced_tol, max_steps, check_every, callback=rec,
                                 desc="compress" if progress else None)
    conv = servo.converged
    st = measures.contact_state(s)
    info = {"steps_compression": n_comp, "converged": bool(conv), "sigma": sigma, "dt": s.dt,
            "dt_over_dt_crit": s.dt / s.dt_crit, "damping": damping,
            "porosity_loaded": measures.porosity(s), "Z_loaded": measures.coordination(st, s.n)[0],
            "p_wall_loaded": float(np.mean(measures.wall_stress(s))),
            "p_lw_loaded": measures.mean_stress(measures.love_weber(s, True, state=st)),
            "unbalanced_loaded": measures.unbalanced_force(s, st)}
    if compression_friction_deg is not None:
        s.material = material
    if unload:
        servo.isotropic(0.0)
        n_un = servo.run_to_target(unload_tol, unbalanced_tol, max_steps, check_every, callback=rec,
                                   desc="unload" if progress else None)
        info["steps_unloading"] = n_un
        info["unload_converged"] = bool(servo.converged)
        info["converged"] = bool(conv and servo.converged)
    st = measures.contact_state(s)
    Z, Zm = measures.coordination(st, s.n)
    wpos = s.walls.positions()
    pk = Packing(radii=s.radii.copy(), positions=s.positions(), lo=wpos[0::2].copy(), hi=wpos[1::2].copy(),
                 porosity=measures.porosity(s), coordination=Z, coordination_mech=Zm, grading=grading(d),
                 seed=seed, material=material.to_dict(), info=info,
                 history={k: np.asarray(v, float) for k, v in hist.items()})
    return (pk, s) if return_system else pk


def periodic_packing(diameters, porosity: float, rng: np.random.Generator, *, material: Material | None = None,
                     friction_deg: float = 0.0, strain_per_step: float = 5e-4, relax_steps: int = 2000,
                     damping: float = 0.3, device: str = "cpu"):
    """A dense disordered packing in a periodic cell (no walls, no wall effects): a loose lattice cloud at solid
    fraction <= 0.25 is compressed affinely (``scale_cell``, ``strain_per_step`` per step, Cundall ``damping``) to the
    solid fraction 1 - ``porosity`` with ``friction_deg`` at the contacts (0: frictionless, the densest random
    packing, porosity ~0.36), then relaxed for ``relax_steps`` steps at that volume. Grains end close to their
    neighbours (many gaps below 0.05 D50, some contacts), unlike a random sequential addition cloud (porosity >=
    0.65). The few remaining contact overlaps (elastic, ~1e-4 D) are removed by shrinking all radii by the largest
    one, so the grains never overlap (the reported porosity includes that shrink).

    Returns (centres (N, 3) in [0, L)^3, radii (N,), L, porosity). Deterministic for a given ``rng`` state; run
    on ``cpu`` so that a campaign case is the same packing on every device."""
    from dataclasses import replace

    from scipy.spatial import cKDTree

    from rev_sim.dem.system import DEMSystem

    d = np.asarray(diameters, float)
    require(math.isfinite(porosity) and 0.36 <= porosity < 0.75, "packing.porosity", porosity,
            "a porosity in [0.36, 0.75) for a DEM periodic packing (frictionless random close packing ~0.36)")
    require(d.size >= 8, "packing.n_grains", d.size, ">= 8 grains for a periodic DEM packing")
    mat = replace(material or Material(), friction_deg=float(friction_deg))
    vs = float(np.sum(math.pi / 6 * d ** 3))
    # the loose start: solid fraction <= 0.25, and at least ceil(N^(1/3))^3 lattice sites of pitch D_max
    L0 = max((vs / 0.25) ** (1 / 3), 1.001 * float(d.max()) * math.ceil(d.size ** (1 / 3) - 1e-9))
    phi0, phi1 = vs / L0 ** 3, 1.0 - porosity
    x = lattice_cloud(d, np.zeros(3), np.full(3, L0), rng)
    perm = spatial_order(x, 2 * float(d.max()))
    d, x = d[perm], x[perm]
    s = DEMSystem(d / 2, x, mat, Domain.periodic_cell((0.0, 0.0, 0.0), (L0, L0, L0)), damping=damping,
                  dt_safety=0.5, device=device)
    f = 1.0 - strain_per_step
    n_c = max(1, int(math.ceil(math.log((phi0 / phi1) ** (1 / 3)) / math.log(f))))
    f_last = ((phi0 / phi1) ** (1 / 3)) / f ** (n_c - 1)   # lands exactly on the target volume
    for k in range(n_c):
        s.scale_cell(f if k < n_c - 1 else f_last)
        s.step(1)
    s.step(int(relax_steps))
    L = float(s.L[0])
    c = np.mod(s.positions(), L)
    r = d / 2
    tree = cKDTree(c, boxsize=L)
    pairs = tree.query_pairs(2 * r.max(), output_type="ndarray")
    if len(pairs):
        dd = c[pairs[:, 1]] - c[pairs[:, 0]]
        dd -= L * np.round(dd / L)
        ratio = np.linalg.norm(dd, axis=1) / (r[pairs[:, 0]] + r[pairs[:, 1]])
        shrink = min(1.0, float(ratio.min()) * (1.0 - 1e-6))
        r = r * shrink
    n_out = 1.0 - float(np.sum(4 / 3 * math.pi * r ** 3)) / L ** 3
    return c, r, L, n_out
