"""The DEM state on the device and its time loop: :class:`DEMSystem`, :class:`Walls`, :class:`Servo`.

Everything is SI (m, kg, s) and float64 on the Warp device (``cpu`` or ``cuda:N``, same kernels). Newton's
law m x'' = sum_c f_c + m g + f_ext (Eq. 5.1) is integrated by velocity Verlet with the contact law of
``rev_sim.dem.kernels`` (Eqs. 5.2-5.5); the step is at most dt_crit = min_i R_i sqrt(rho_s/E) (Eq. 5.6).

Coupling API (used by the LBM coupling): ``system.run(n)`` advances n steps; ``system.set_external_forces(F, T)``
sets per-grain forces/torques (N), kept until changed (e.g. capillary forces); ``system.positions()``,
``system.radii`` read the state back; ``system.walls`` drives the walls and ``Servo`` controls their stress.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from rev2dike.errors import InputError, InstabilityError, require
from rev_sim.dem.params import WALL_NAMES, Domain, Material

log = logging.getLogger(__name__)


_WP = None


def _wp():
    global _WP
    if _WP is None:
        from rev2dike.provenance import init_warp

        _WP = init_warp()
    return _WP


def check_overlaps(positions: np.ndarray, radii: np.ndarray, domain: Domain, tol: float) -> None:
    """Raise InputError if two grains overlap by more than ``tol`` times the smaller radius (cKDTree, O(N log N))."""
    from scipy.spatial import cKDTree

    if len(radii) < 2:
        return
    L = domain.lengths
    per = np.asarray(domain.periodic)
    pts = positions.copy()
    boxsize = None
    if per.all():
        pts = np.asarray(domain.lo) + np.mod(pts - np.asarray(domain.lo), L)
        boxsize = L
    elif per.any():
        # mixed periodicity: cKDTree needs all-or-none; shift periodic axes and use a large box on the others
        big = (pts.max(0) - pts.min(0)) + 10 * radii.max() + 1.0
        boxsize = np.where(per, L, big * 4)
        pts = np.where(per, np.mod(pts - np.asarray(domain.lo), L), pts - pts.min(0))
    tree = cKDTree(pts - (np.asarray(domain.lo) if per.all() else 0.0), boxsize=boxsize) if boxsize is not None \
        else cKDTree(pts)
    pairs = tree.query_pairs(2.0 * float(radii.max()), output_type="ndarray")
    if len(pairs) == 0:
        return
    d = pts[pairs[:, 1]] - pts[pairs[:, 0]]
    if boxsize is not None:
        d = d - np.where(per, L, 0.0) * np.round(d / np.where(per, L, 1.0))
    dist = np.linalg.norm(d, axis=1)
    ov = radii[pairs[:, 0]] + radii[pairs[:, 1]] - dist
    rel = ov / np.minimum(radii[pairs[:, 0]], radii[pairs[:, 1]])
    k = int(np.argmax(rel))
    if rel[k] > tol:
        i, j = (int(v) for v in pairs[k])
        raise InputError("dem.positions", f"grains {i} and {j} overlap by {rel[k]:.3g} R_min",
                         f"initial overlaps <= {tol:g} of the smaller radius", "move them apart or raise overlap_tol")


class Walls:
    """The six planar walls of a box: ``x-``, ``x+``, ``y-``, ``y+``, ``z-``, ``z+`` (inward normals +e, -e).

    Each wall is removed, position-controlled (prescribed velocity; 0 = fixed) or stress-controlled (the servo
    drives it to a target normal stress). Positions and velocities live on the device; setters write there.
    """

    def __init__(self, system: "DEMSystem", domain: Domain):
        from rev_sim.dem import kernels as K

        wp = _wp()
        self._s = system
        self._K = K
        dev = system.device
        mode = np.full(6, K.WALL_OFF, np.int32)
        for n in domain.walls:
            mode[WALL_NAMES.index(n)] = K.WALL_VELOCITY
        pos = np.array([domain.lo[0], domain.hi[0], domain.lo[1], domain.hi[1], domain.lo[2], domain.hi[2]])
        self._mode_h = mode
        self.mode = wp.array(mode, dtype=wp.int32, device=dev)
        self.pos = wp.array(pos, dtype=wp.float64, device=dev)
        self.vel = wp.zeros(6, dtype=wp.float64, device=dev)
        self.target = wp.zeros(6, dtype=wp.float64, device=dev)
        self.force = wp.zeros(6, dtype=wp.float64, device=dev)
        self.stiff = wp.zeros(6, dtype=wp.float64, device=dev)
        self.ncont = wp.zeros(6, dtype=wp.int32, device=dev)
        self._gain = 0.05
        self._v_max = 0.0  # set by the system (a fraction of R_min per step)

    @property
    def gain(self) -> float:
        """Servo gain: fraction of the elastic force error corrected per step."""
        return self._gain

    @gain.setter
    def gain(self, g: float) -> None:
        self._gain = float(g)
        self._s._invalidate()

    @property
    def v_max(self) -> float:
        """Largest wall speed (m/s) under servo control."""
        return self._v_max

    @v_max.setter
    def v_max(self, v: float) -> None:
        self._v_max = float(v)
        self._s._invalidate()

    @staticmethod
    def _index(name: str) -> int:
        require(name in WALL_NAMES, "wall", name, f"one of {WALL_NAMES}")
        return WALL_NAMES.index(name)

    def _set(self, arr, i: int, value: float):
        h = arr.numpy().copy()
        h[i] = value
        arr.assign(h)

    def _set_mode(self, i: int, mode: int):
        self._mode_h[i] = mode
        self.mode.assign(self._mode_h)

    def active(self, name: str) -> bool:
        return bool(self._mode_h[self._index(name)] != self._K.WALL_OFF)

    def remove(self, *names: str) -> None:
        """Remove walls at run time (their contacts vanish at the next step)."""
        for n in names:
            i = self._index(n)
            self._set_mode(i, self._K.WALL_OFF)
            self._set(self.vel, i, 0.0)

    def fix(self, *names: str) -> None:
        for n in names:
            self.set_velocity(n, 0.0)

    def set_velocity(self, name: str, velocity: float) -> None:
        """Position control: the wall moves at ``velocity`` (m/s, along +axis) from now on."""
        i = self._index(name)
        require(math.isfinite(velocity), "wall velocity", velocity, "a finite speed (m/s)")
        require(self._mode_h[i] != self._K.WALL_OFF, "wall", name, "an active wall (it was removed)")
        self._set_mode(i, self._K.WALL_VELOCITY)
        self._set(self.vel, i, float(velocity))

    def set_stress(self, name: str, sigma: float) -> None:
        """Stress control: the servo moves the wall until its normal stress is ``sigma`` (Pa, compression > 0)."""
        i = self._index(name)
        require(math.isfinite(sigma) and sigma >= 0, "wall target stress", sigma, "a stress >= 0 (Pa)")
        require(self._mode_h[i] != self._K.WALL_OFF, "wall", name, "an active wall (it was removed)")
        self._set_mode(i, self._K.WALL_STRESS)
        self._set(self.target, i, float(sigma))

    def positions(self) -> np.ndarray:
        return self.pos.numpy().copy()

    def forces(self) -> np.ndarray:
        """Normal force on each wall during the last step (N), 0 for removed walls."""
        return self.force.numpy().copy()

    def lengths(self) -> np.ndarray:
        """Box lengths: wall gaps on walled axes, the cell length on periodic axes, nan where a wall is missing."""
        p = self.positions()
        out = np.empty(3)
        for a in range(3):
            if self._s.domain.periodic[a]:
                out[a] = self._s.L[a]
            elif self._mode_h[2 * a] != self._K.WALL_OFF and self._mode_h[2 * a + 1] != self._K.WALL_OFF:
                out[a] = p[2 * a + 1] - p[2 * a]
            else:
                out[a] = np.nan
        return out

    def stresses(self) -> np.ndarray:
        """Normal stress on each wall (Pa, compression > 0): force / area of the current box face."""
        L = self.lengths()
        f = self.forces()
        s = np.full(6, np.nan)
        for w in range(6):
            if self._mode_h[w] == self._K.WALL_OFF:
                continue
            a = w // 2
            area = np.prod([L[b] for b in range(3) if b != a])
            s[w] = f[w] / area
        return s

    def contacts(self) -> np.ndarray:
        return self.ncont.numpy().copy()


class DEMSystem:
    """Polydisperse spheres with linear spring / Cundall-Strack contacts (thesis section 5.2) on a Warp device.

    Parameters (SI): ``radii`` (N,), ``positions`` (N, 3), ``material`` (:class:`Material`), ``domain``
    (:class:`Domain`: box with walls or periodic cell); ``dt`` (s, default ``dt_safety`` * dt_crit, refused above
    dt_crit, Eq. 5.6); ``gravity`` (m/s^2 vector); ``damping``: non-viscous Cundall damping coefficient in [0, 1)
    (YADE's usual 0.2 for quasi-static runs); ``skin``: Verlet skin (m, default 0.2 R_min); ``overlap_tol``:
    allowed initial overlap as a fraction of the smaller radius; ``velocities``: initial velocities (N, 3);
    ``outside_ok``: accept grains whose centre lies behind a wall (walls are one-sided: they act on the grains
    whose centre is on their inner side), e.g. a rough base wider than a column.
    """

    def __init__(self, radii, positions, material: Material | None = None, domain: Domain | None = None, *,
                 dt: float | None = None, dt_safety: float = 0.5, gravity=(0.0, 0.0, 0.0), damping: float = 0.0,
                 skin: float | None = None, overlap_tol: float = 0.01, velocities=None, device: str = "cpu",
                 check_every: int | None = None, max_neighbours: int = 24, outside_ok: bool = False):
        material = material or Material()
        r = np.asarray(radii, dtype=np.float64).reshape(-1)
        x = np.asarray(positions, dtype=np.float64)
        require(r.size >= 1, "dem.radii", r.size, "at least one grain")
        require(bool(np.all(np.isfinite(r)) and np.all(r > 0)), "dem.radii",
                float(r[~(np.isfinite(r) & (r > 0))][0]) if not np.all(np.isfinite(r) & (r > 0)) else None,
                "radii > 0 (m)")
        require(x.shape == (r.size, 3) and bool(np.all(np.isfinite(x))), "dem.positions", x.shape,
                f"a finite array of shape ({r.size}, 3) (m)")
        require(domain is not None, "dem.domain", None, "a Domain (Domain.box or Domain.periodic_cell)")
        require(math.isfinite(damping) and 0 <= damping < 1, "dem.damping", damping, "a coefficient in [0, 1)")
        require(math.isfinite(dt_safety) and 0 < dt_safety <= 1, "dem.dt_safety", dt_safety, "a factor in (0, 1]")
        g = np.asarray(gravity, dtype=np.float64).reshape(-1)
        require(g.shape == (3,) and bool(np.all(np.isfinite(g))), "dem.gravity", gravity, "a finite 3-vector (m/s^2)")
        self._material, self.domain = material, domain
        self._cmds = None
        self._graph = None
        self.n = int(r.size)
        rmax, rmin = float(r.max()), float(r.min())
        L = domain.lengths
        for a in range(3):
            require(L[a] > 2 * rmax, f"dem.domain.{'xyz'[a]}", float(L[a]),
                    f"a box length > the largest grain diameter {2 * rmax:.4g} m")
        self.skin = 0.2 * rmin if skin is None else float(skin)
        require(math.isfinite(self.skin) and self.skin > 0, "dem.skin", skin, "a Verlet skin > 0 (m)")
        for a in range(3):
            if domain.periodic[a]:
                need = 2 * (2 * rmax + self.skin)
                require(L[a] >= need, f"dem.domain.{'xyz'[a]}", float(L[a]),
                        f"a periodic length >= 2 (2 R_max + skin) = {need:.4g} m (minimum image)")
        lo, hi = np.asarray(domain.lo), np.asarray(domain.hi)
        for a in range(3):
            if domain.periodic[a]:
                continue
            for side, name in ((0, f"{'xyz'[a]}-"), (1, f"{'xyz'[a]}+")):
                if name not in domain.walls:
                    continue
                gap = (x[:, a] - lo[a]) if side == 0 else (hi[a] - x[:, a])
                if not outside_ok:
                    k = int(np.argmin(gap))
                    require(gap[k] > 0, "dem.positions", f"grain {k} has its centre outside wall {name}",
                            "grain centres inside the box (or outside_ok=True: walls are one-sided)")
                pen = np.where(gap > 0, (r - gap) / r, 0.0)
                k = int(np.argmax(pen))
                require(pen[k] <= overlap_tol, "dem.positions", f"grain {k} crosses wall {name} by {pen[k]:.3g} R",
                        f"grains inside the box (overlap with a wall <= {overlap_tol:g} R)")
        check_overlaps(x, r, domain, overlap_tol)
        self.dt_crit = material.dt_crit(rmin)
        if dt is None:
            dt = dt_safety * self.dt_crit
        require(math.isfinite(dt) and 0 < dt <= self.dt_crit, "dem.dt", dt,
                f"0 < dt <= dt_crit = min R sqrt(rho_s/E) = {self.dt_crit:.4g} s (Eq. 5.6)")
        self.dt = float(dt)
        self.gravity = g
        self.damping = float(damping)
        self.device = device
        self.L = L.astype(np.float64)
        self.lo = lo.astype(np.float64)
        self.periodic = tuple(int(p) for p in domain.periodic)
        self.r_min, self.r_max = rmin, rmax
        self.time = 0.0
        self.steps = 0
        self.n_rebuilds = 0
        self.check_every = 10 if check_every is None else int(check_every)
        self.use_graph = True  # replay check_every steps as one captured graph (CUDA graph; Warp's CPU graph on cpu)
        require(self.check_every >= 1, "dem.check_every", check_every, "an integer >= 1")

        wp = _wp()
        from rev_sim.dem import kernels as K

        self._K = K
        self.radii = r.copy()
        mass = material.rho * 4.0 / 3.0 * math.pi * r ** 3
        self.mass = mass
        self.x = wp.array(x, dtype=wp.vec3d, device=device)
        if self.domain.periodic != (False, False, False):
            xh = x.copy()
            for a in range(3):
                if self.domain.periodic[a]:
                    xh[:, a] = lo[a] + np.mod(xh[:, a] - lo[a], L[a])
            self.x.assign(xh)
        v0 = np.zeros((self.n, 3)) if velocities is None else np.asarray(velocities, np.float64)
        require(v0.shape == (self.n, 3) and bool(np.all(np.isfinite(v0))), "dem.velocities", v0.shape,
                f"a finite array of shape ({self.n}, 3) (m/s)")
        self.v = wp.array(v0, dtype=wp.vec3d, device=device)
        self.w = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.f = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.t = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.ext_f = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.ext_t = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.r_d = wp.array(r, dtype=wp.float64, device=device)
        self.m_d = wp.array(mass, dtype=wp.float64, device=device)
        self._inv_m_h = 1.0 / mass
        self._inv_i_h = 1.0 / (0.4 * mass * r ** 2)
        self.inv_m = wp.array(self._inv_m_h, dtype=wp.float64, device=device)
        self.inv_i = wp.array(self._inv_i_h, dtype=wp.float64, device=device)
        self.x_ref = wp.zeros(self.n, dtype=wp.vec3d, device=device)
        self.L_d = wp.array([self.L], dtype=wp.vec3d, device=device)  # cell lengths read by the step kernels
        self.wall_ft = wp.zeros(self.n * 6, dtype=wp.vec3d, device=device)
        self.wall_fc = wp.zeros(self.n * 6, dtype=wp.vec3d, device=device)
        self.walls = Walls(self, domain)
        self.walls.v_max = 1e-3 * rmin / self.dt
        self.max_nb = int(max_neighbours)
        self.nb_count = wp.zeros(self.n, dtype=wp.int32, device=device)
        self.nb_idx = wp.zeros(self.n * self.max_nb, dtype=wp.int32, device=device)
        self.nb_ft = wp.zeros(self.n * self.max_nb, dtype=wp.vec3d, device=device)
        self.nb_fc = wp.zeros(self.n * self.max_nb, dtype=wp.vec3d, device=device)
        self._grid_cap = 0
        self._affine_acc = 0.0
        self._scratch = wp.zeros(2, dtype=wp.float64, device=device)
        self._need = wp.zeros(1, dtype=wp.int32, device=device)
        self._rebuild()
        self._compute_forces()

    @property
    def material(self) -> Material:
        return self._material

    @material.setter
    def material(self, m: Material) -> None:
        """Change the contact parameters at run time (e.g. friction); dt stays, refused if above the new dt_crit."""
        require(isinstance(m, Material), "dem.material", m, "a Material")
        dtc = m.dt_crit(self.r_min)
        require(self.dt <= dtc, "dem.dt", self.dt, f"<= dt_crit = {dtc:.4g} s of the new material (Eq. 5.6)")
        self._material = m
        self.dt_crit = dtc
        self._invalidate()

    def _invalidate(self) -> None:
        """Recorded launches / CUDA graph are stale (a parameter or an array changed)."""
        self._cmds = None
        self._graph = None

    # ------------------------------------------------------------------ state access
    def positions(self) -> np.ndarray:
        """Grain centres (N, 3), m (wrapped into the cell on periodic axes)."""
        return self.x.numpy().copy()

    def velocities(self) -> np.ndarray:
        return self.v.numpy().copy()

    def angular_velocities(self) -> np.ndarray:
        return self.w.numpy().copy()

    def forces(self) -> np.ndarray:
        """Resultant force on each grain at the last step (contacts + gravity + external), N."""
        return self.f.numpy().copy()

    def set_velocities(self, v, w=None) -> None:
        v = np.asarray(v, np.float64)
        require(v.shape == (self.n, 3) and bool(np.all(np.isfinite(v))), "dem.velocities", v.shape,
                f"a finite array of shape ({self.n}, 3)")
        self.v.assign(v)
        if w is not None:
            w = np.asarray(w, np.float64)
            require(w.shape == (self.n, 3), "dem.angular_velocities", w.shape, f"shape ({self.n}, 3)")
            self.w.assign(w)

    def set_external_forces(self, forces=None, torques=None) -> None:
        """Per-grain external forces (N) and torques (N m), e.g. capillary forces; applied every step until changed.

        Accepts numpy arrays of shape (N, 3) or Warp ``vec3d`` arrays on the system's device (copied)."""
        wp = _wp()
        for arr, val, name in ((self.ext_f, forces, "forces"), (self.ext_t, torques, "torques")):
            if val is None:
                continue
            if isinstance(val, wp.array):
                require(val.shape == (self.n,), f"dem.external_{name}", val.shape, f"a warp array of {self.n} vec3d")
                wp.copy(arr, val)
            else:
                a = np.asarray(val, np.float64)
                require(a.shape == (self.n, 3) and bool(np.all(np.isfinite(a))), f"dem.external_{name}", a.shape,
                        f"a finite array of shape ({self.n}, 3)")
                arr.assign(a)
        # F at the current step must include the new external load for the next half kick
        self._compute_forces()

    def set_fixed(self, ids, fixed: bool = True) -> None:
        """Fix grains (infinite mass and inertia: they do not move) or release them."""
        ids = np.atleast_1d(np.asarray(ids, int))
        require(bool(np.all((ids >= 0) & (ids < self.n))), "dem.fixed", ids.tolist()[:5], f"grain ids in [0, {self.n})")
        inv_m = self.inv_m.numpy().copy()
        inv_i = self.inv_i.numpy().copy()
        inv_m[ids] = 0.0 if fixed else self._inv_m_h[ids]
        inv_i[ids] = 0.0 if fixed else self._inv_i_h[ids]
        self.inv_m.assign(inv_m)
        self.inv_i.assign(inv_i)
        if fixed:
            v = self.v.numpy().copy()
            v[ids] = 0.0
            self.v.assign(v)

    def set_gravity(self, g) -> None:
        g = np.asarray(g, np.float64).reshape(-1)
        require(g.shape == (3,) and bool(np.all(np.isfinite(g))), "dem.gravity", g, "a finite 3-vector (m/s^2)")
        self.gravity = g
        self._invalidate()
        self._compute_forces()

    def set_damping(self, damping: float) -> None:
        require(math.isfinite(damping) and 0 <= damping < 1, "dem.damping", damping, "a coefficient in [0, 1)")
        self.damping = float(damping)
        self._invalidate()

    def set_dt(self, dt: float) -> None:
        require(math.isfinite(dt) and 0 < dt <= self.dt_crit, "dem.dt", dt,
                f"0 < dt <= dt_crit = {self.dt_crit:.4g} s (Eq. 5.6)")
        self.dt = float(dt)
        self._invalidate()

    # ------------------------------------------------------------------ neighbour list
    def _grid(self):
        """Cell grid for the current configuration: cells >= 2 R_max + skin, at most ~4 N cells."""
        wp = _wp()
        h0 = 2.0 * self.r_max + self.skin
        origin = np.zeros(3)
        dims = np.ones(3, int)
        h = np.zeros(3)
        if any(not p for p in self.periodic):
            lo_b = wp.array(np.full(3, np.inf), dtype=wp.float64, device=self.device)
            hi_b = wp.array(np.full(3, -np.inf), dtype=wp.float64, device=self.device)
            wp.launch(self._K.bounds_kernel, dim=self.n, inputs=[self.x, lo_b, hi_b], device=self.device)
            blo, bhi = lo_b.numpy(), hi_b.numpy()
        for a in range(3):
            if self.periodic[a]:
                dims[a] = max(1, int(self.L[a] // h0))
                h[a] = self.L[a] / dims[a]
                origin[a] = self.lo[a]
            else:
                span = max(bhi[a] - blo[a], h0)
                dims[a] = max(1, int(span // h0))
                h[a] = span / dims[a] * (1 + 1e-12)
                origin[a] = blo[a]
        cap = max(4 * self.n, 64)
        while int(np.prod(dims)) > cap:
            for a in range(3):
                if not self.periodic[a] and dims[a] > 1:
                    dims[a] = max(1, dims[a] // 2)
                    h[a] = max(bhi[a] - blo[a], h0) / dims[a] * (1 + 1e-12)
            if all(self.periodic[a] or dims[a] == 1 for a in range(3)):
                break
        return origin, 1.0 / h, dims

    def _rebuild(self) -> None:
        wp = _wp()
        K = self._K
        dev = self.device
        origin, inv_h, dims = self._grid()
        nc = int(np.prod(dims))
        if nc > self._grid_cap:
            self._grid_cap = max(nc, int(1.25 * nc))
            self._counts = wp.zeros(self._grid_cap, dtype=wp.int32, device=dev)
            self._start = wp.zeros(self._grid_cap, dtype=wp.int32, device=dev)
            self._fill = wp.zeros(self._grid_cap, dtype=wp.int32, device=dev)
            self._cell_of = wp.zeros(self.n, dtype=wp.int32, device=dev)
            self._sorted = wp.zeros(self.n, dtype=wp.int32, device=dev)
        self._counts.zero_()
        self._fill.zero_()
        gargs = (wp.vec3d(*origin), wp.vec3d(*inv_h), wp.vec3i(*[int(d) for d in dims]), wp.vec3i(*self.periodic))
        wp.launch(K.cell_count_kernel, dim=self.n, inputs=[self.x, *gargs, self._cell_of, self._counts], device=dev)
        wp.utils.array_scan(self._counts, self._start, inclusive=False)
        wp.launch(K.cell_scatter_kernel, dim=self.n, inputs=[self._cell_of, self._start, self._fill, self._sorted],
                  device=dev)
        old_max = self.max_nb
        while True:
            sc = getattr(self, "_nb_scratch", None)
            if sc is None or sc[1].shape[0] != self.n * self.max_nb:
                # scratch lists (reused across rebuilds; entries beyond a row's count are never read)
                sc = (wp.zeros(self.n, dtype=wp.int32, device=dev),
                      wp.zeros(self.n * self.max_nb, dtype=wp.int32, device=dev),
                      wp.zeros(self.n * self.max_nb, dtype=wp.vec3d, device=dev),
                      wp.zeros(self.n * self.max_nb, dtype=wp.vec3d, device=dev))
                self._nb_scratch = sc
            cnt, idx, ft, fc = sc
            self._need.zero_()
            wp.launch(K.build_pairs_kernel, dim=self.n,
                      inputs=[self.x, self.r_d, *gargs, wp.vec3d(*self.L), wp.float64(self.skin), self._start,
                              self._counts, self._sorted, self.max_nb, cnt, idx, self._need], device=dev)
            need = int(self._need.numpy()[0])
            if need <= self.max_nb:
                break
            log.debug("neighbour list: %d > %d per grain, growing", need, self.max_nb)
            self.max_nb = need + 4  # the old arrays keep their row length old_max for the transfer
        wp.launch(K.transfer_history_kernel, dim=self.n,
                  inputs=[old_max, self.nb_count, self.nb_idx, self.nb_ft, self.nb_fc, self.max_nb, cnt, idx, ft, fc],
                  device=dev)
        if self.max_nb == old_max:
            # same row length: copy into the arrays the recorded launches / CUDA graph point to
            wp.copy(self.nb_count, cnt)
            wp.copy(self.nb_idx, idx)
            wp.copy(self.nb_ft, ft)
            wp.copy(self.nb_fc, fc)
        else:
            self.nb_count, self.nb_idx, self.nb_ft, self.nb_fc = cnt, idx, ft, fc
            self._nb_scratch = None  # the scratch arrays became the lists
            self._invalidate()
        wp.copy(self.x_ref, self.x)
        self._affine_acc = 0.0
        self.n_rebuilds += 1

    def _needs_rebuild(self) -> bool:
        wp = _wp()
        self._scratch.zero_()
        wp.launch(self._K.max_disp_kernel, dim=self.n,
                  inputs=[self.x, self.x_ref, self.v, wp.vec3d(*self.L), wp.vec3i(*self.periodic), self._scratch],
                  device=self.device)
        d2, v2 = (float(v) for v in self._scratch.numpy())
        if not (math.isfinite(d2) and math.isfinite(v2)):
            raise InstabilityError("grain displacement", "neighbour check", self.steps,
                                   "a position or velocity is NaN or infinite (dt too large or a grain escaped)")
        # a pair's gap shrinks by at most twice the largest displacement (now and over the steps to the next
        # check, with a 1.5 margin on the speed), plus what affine cell strains took since the build
        ahead = 1.5 * self.check_every * self.dt * math.sqrt(v2)
        return 2.0 * (math.sqrt(d2) + ahead) + self._affine_acc >= self.skin

    def scale_cell(self, factors) -> None:
        """Homogeneous strain of a periodic cell: L_k <- f_k L_k and x <- lo + (x - lo) f_k on periodic axes
        (f_k = 1 on the others). Used for periodic isotropic compression (and later triaxial cells)."""
        wp = _wp()
        f = np.broadcast_to(np.asarray(factors, dtype=float), (3,)).copy()
        require(bool(np.all(np.isfinite(f)) and np.all(f > 0)), "dem.cell_scale", factors, "factors > 0")
        for a in range(3):
            if not self.periodic[a]:
                require(f[a] == 1.0, "dem.cell_scale", factors, "1 on non-periodic axes (move the walls instead)")
        newL = self.L * f
        for a in range(3):
            if self.periodic[a]:
                need = 2 * (2 * self.r_max + self.skin)
                require(newL[a] >= need, f"dem.cell.{'xyz'[a]}", float(newL[a]),
                        f"a periodic length >= 2 (2 R_max + skin) = {need:.4g} m")
        wp.launch(self._K.scale_positions_kernel, dim=self.n,
                  inputs=[self.x, self.x_ref, wp.vec3d(*self.lo), wp.vec3d(*f)], device=self.device)
        self.L = newL
        self.L_d.assign(np.asarray([newL]))
        if any(not p for p in self.periodic):
            self._invalidate()  # the wall servo reads the cell bounds as launch arguments (mixed domains)
        self._affine_acc += float(max(0.0, 1.0 - f.min())) * (2.0 * self.r_max + self.skin)

    # ------------------------------------------------------------------ time loop
    def _force_args(self):
        wp = _wp()
        m = self.material
        return wp.float64(m.E), wp.float64(m.alpha), wp.float64(m.zeta), wp.float64(self.dt)

    def _compute_forces(self) -> None:
        """F(t) from the current state (without moving): gravity + external + contacts."""
        wp = _wp()
        K = self._K
        dev = self.device
        # reset F to gravity + external with a zero-length drift (dt = 0) kick
        wp.launch(K.kick_drift_kernel, dim=self.n,
                  inputs=[self.x, self.v, self.w, self.f, self.t, self.m_d, self.inv_m, self.inv_i, self.ext_f,
                          self.ext_t, wp.vec3d(*self.gravity), wp.float64(0.0), wp.float64(0.0),
                          wp.vec3d(*self.lo), self.L_d, wp.vec3i(*self.periodic)], device=dev)
        self.walls.force.zero_()
        self.walls.stiff.zero_()
        self.walls.ncont.zero_()
        # the tangential increments use dt = 0 here: the history is not advanced by this evaluation
        self._contacts(dt=0.0)

    def _contacts(self, dt: float) -> None:
        wp = _wp()
        K = self._K
        dev = self.device
        m = self.material
        E, alpha, zeta = wp.float64(m.E), wp.float64(m.alpha), wp.float64(m.zeta)
        per = wp.vec3i(*self.periodic)
        wp.launch(K.pair_forces_kernel, dim=self.n,
                  inputs=[self.x, self.v, self.w, self.r_d, self.m_d, self.L_d, per, E, alpha, wp.float64(m.mu), zeta,
                          wp.float64(dt), self.max_nb, self.nb_count, self.nb_idx, self.nb_ft, self.nb_fc, self.f,
                          self.t], device=dev)
        W = self.walls
        wp.launch(K.wall_forces_kernel, dim=self.n,
                  inputs=[self.x, self.v, self.w, self.r_d, self.m_d, W.mode, W.pos, W.vel, E, alpha,
                          wp.float64(m.mu_wall), zeta, wp.float64(dt), self.wall_ft, self.wall_fc, self.f, self.t,
                          W.force, W.stiff, W.ncont], device=dev)

    def _build_cmds(self) -> None:
        """Record the launches of one time step (replayed with little Python overhead; captured as a CUDA
        graph of ``check_every`` steps on GPUs)."""
        wp = _wp()
        K = self._K
        dev = self.device
        m = self.material
        dt = wp.float64(self.dt)
        damp = wp.float64(self.damping)
        E, alpha, zeta = wp.float64(m.E), wp.float64(m.alpha), wp.float64(m.zeta)
        lo, per = wp.vec3d(*self.lo), wp.vec3i(*self.periodic)
        hi = wp.vec3d(*(self.lo + self.L))
        W = self.walls
        rec = dict(device=dev, record_cmd=True)
        self._cmds = [
            wp.launch(K.kick_drift_kernel, dim=self.n,
                      inputs=[self.x, self.v, self.w, self.f, self.t, self.m_d, self.inv_m, self.inv_i, self.ext_f,
                              self.ext_t, wp.vec3d(*self.gravity), damp, dt, lo, self.L_d, per], **rec),
            wp.launch(K.walls_update_kernel, dim=1,
                      inputs=[W.mode, W.pos, W.vel, W.target, W.force, W.stiff, W.ncont, wp.float64(W.gain),
                              wp.float64(W.v_max), dt, per, lo, hi], **rec),
            wp.launch(K.pair_forces_kernel, dim=self.n,
                      inputs=[self.x, self.v, self.w, self.r_d, self.m_d, self.L_d, per, E, alpha, wp.float64(m.mu),
                              zeta, dt, self.max_nb, self.nb_count, self.nb_idx, self.nb_ft, self.nb_fc, self.f, self.t],
                      **rec),
            wp.launch(K.wall_forces_kernel, dim=self.n,
                      inputs=[self.x, self.v, self.w, self.r_d, self.m_d, W.mode, W.pos, W.vel, E, alpha,
                              wp.float64(m.mu_wall), zeta, dt, self.wall_ft, self.wall_fc, self.f, self.t, W.force,
                              W.stiff, W.ncont], **rec),
            wp.launch(K.kick_kernel, dim=self.n,
                      inputs=[self.v, self.w, self.f, self.t, self.inv_m, self.inv_i, damp, dt], **rec),
        ]
        self._graph = None

    def _launch_steps(self, k: int) -> None:
        for _ in range(k):
            for c in self._cmds:
                c.launch()

    def step(self, n: int = 1) -> None:
        """Advance ``n`` time steps (velocity Verlet; walls and servo move once per step).

        The neighbour list is checked every ``check_every`` steps (rebuilt when a grain may have moved more than
        skin/2 by the next check). The ``check_every`` steps between checks run as one captured graph (a CUDA graph
        on GPUs, Warp's CPU graph on ``cpu``); ``use_graph = False`` replays the recorded launches one by one."""
        wp = _wp()
        n = int(n)
        while n > 0:
            if self._cmds is None:
                self._build_cmds()
            # steps to the next neighbour check
            k = min(n, self.check_every - (self.steps % self.check_every))
            if self.use_graph and k == self.check_every:
                if self._graph is None:
                    try:
                        with wp.ScopedCapture(device=self.device, force_module_load=False) as cap:
                            self._launch_steps(k)
                        self._graph = cap.graph
                    except Exception as e:  # graph capture unsupported here: plain launches from now on
                        log.warning("graph capture failed on %s (%s); using plain launches", self.device, e)
                        self.use_graph = False
                        self._graph = None
                        self._launch_steps(k)
                    else:
                        wp.capture_launch(self._graph)
                else:
                    wp.capture_launch(self._graph)
            else:
                self._launch_steps(k)
            self.steps += k
            self.time += k * self.dt
            n -= k
            if self.steps % self.check_every == 0 and self._needs_rebuild():
                self._rebuild()
                # the list was built at x(t + dt); the forces of this step came from the old list, which was still
                # valid (rebuild before any pair could come closer than the skin allows)

    def run(self, n: int, every: int = 0, callback=None, desc: str | None = None) -> None:
        """Advance ``n`` steps; every ``every`` steps call ``callback(system)`` (e.g. a :class:`ScalarLog`).

        Raises :class:`InstabilityError` when the kinetic energy becomes NaN (checked at each callback and at the
        end)."""
        n = int(n)
        require(n >= 0, "steps", n, "an integer >= 0")
        bar = None
        if desc:
            from rev2dike.progress import progress

            bar = progress(n, desc=desc, unit="step")
        done = 0
        chunk = every if every and every > 0 else n
        while done < n:
            k = min(chunk, n - done)
            self.step(k)
            done += k
            if bar is not None:
                bar.update(k)
            if callback is not None and every:
                callback(self)
            self._check_finite()
        if bar is not None:
            bar.close()

    def _check_finite(self) -> None:
        v = self.v.numpy()
        if not np.all(np.isfinite(v)):
            i = int(np.argmax(~np.isfinite(v).all(axis=1)))
            raise InstabilityError("grain velocity", f"grain {i}", self.steps, "NaN or infinite (dt too large?)")

    # ------------------------------------------------------------------ energies (quick access)
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J) at the current (full) step."""
        v = self.v.numpy()
        w = self.w.numpy()
        inertia = 0.4 * self.mass * self.radii ** 2
        return float(0.5 * np.sum(self.mass * np.sum(v * v, axis=1)) + 0.5 * np.sum(inertia * np.sum(w * w, axis=1)))

    def write_vtu(self, path) -> None:
        """Particle snapshot for ParaView (positions, radius, velocity, angular velocity, force, id)."""
        from rev_sim.vtk import write_particles_vtu

        write_particles_vtu(path, self.positions(), self.radii,
                            {"velocity": self.velocities(), "angular_velocity": self.angular_velocities(),
                             "force": self.forces(), "id": np.arange(self.n, dtype=np.int32)})
