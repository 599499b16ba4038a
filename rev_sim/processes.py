"""Drying and wetting processes on the phase field (thesis section 6.2, Eqs. 6.1-6.3).

Evaporation / condensation shift the interface by ``d_xi`` lattice units along its normal by adding
``dphi = (4/W) phi (1 - phi) d_xi`` to phi (Eq. 6.2, the derivative of the equilibrium tanh profile
phi_eq(xi) = (1 + tanh(2 xi / W)) / 2), with ``d_xi < 0`` for evaporation (Eq. 6.3a) and ``> 0`` for condensation
(Eq. 6.3b). :func:`phase_shift` picks ``d_xi`` so that the *intended* volume change ``dV`` (lu^3) is met:
``dV = (4/W) d_xi sum_fluid phi (1 - phi)``, applied in sub-shifts of at most ``max_dxi`` (1 lu by default,
REFERENCE.md section 5) and, with ``max_frac``, of at most that fraction of the water present (a cluster thinner
than W is nearly all interface: issue #5, :func:`apply_to_solver`), with phi clamped to [0, 1] (for |c| =
(4/W) |d_xi| <= 1 the map phi -> phi + c phi (1 - phi) sends [0, 1] into itself, so the clamp only removes float
round-off); the volume lost by clamping is made up by the next sub-shift.
It refuses (``InputError``) to remove more water than exists and to act on a field without interface (nothing to
shift: seed bridges first). After a shift the populations are reset to their equilibria with the new phi (u and p
kept), then the caller relaxes (``equilibrate``).
"""

from __future__ import annotations

import math

import numpy as np

from rev2dike.errors import InputError, require

_K = None


def _kernels():
    global _K
    if _K is None:
        import warp as wp

        @wp.kernel
        def interface_sum(phi: wp.array3d(dtype=wp.float32), solid: wp.array3d(dtype=wp.int32),
                          out: wp.array(dtype=wp.float64)):
            i, j, k = wp.tid()
            if solid[i, j, k] < 0:
                ph = wp.float64(phi[i, j, k])
                wp.atomic_add(out, 0, ph * (wp.float64(1.0) - ph))
                wp.atomic_add(out, 1, ph)

        @wp.kernel
        def shift(phi: wp.array3d(dtype=wp.float32), solid: wp.array3d(dtype=wp.int32), c: float):
            """phi += c phi (1 - phi), c = (4/W) d_xi (Eq. 6.3), clamped to [0, 1], fluid nodes only."""
            i, j, k = wp.tid()
            if solid[i, j, k] < 0:
                ph = phi[i, j, k]
                phi[i, j, k] = wp.clamp(ph + c * ph * (1.0 - ph), 0.0, 1.0)

        class K:
            pass

        K.interface_sum, K.shift = interface_sum, shift
        _K = K
    return _K


def sums(phi, solid, device: str) -> tuple[float, float]:
    """(sum phi (1 - phi), sum phi) over fluid nodes (Warp arrays)."""
    import warp as wp

    K = _kernels()
    out = wp.zeros(2, dtype=wp.float64, device=device)
    wp.launch(K.interface_sum, dim=phi.shape, inputs=[phi, solid, out], device=device)
    a = out.numpy()
    return float(a[0]), float(a[1])


def phase_shift(phi, solid, dV: float, W: float, device: str = "cpu", max_dxi: float = 1.0,
                max_sub: int = 200, rtol: float = 1e-4, max_frac: float | None = None) -> dict:
    """Change the water volume by ``dV`` lu^3 (< 0 evaporation, > 0 condensation) with Eq. 6.3 (in place).

    Returns ``{"dV_target", "dV", "d_xi", "n_sub", "volume_before", "volume_after"}``.
    """
    import warp as wp

    require(math.isfinite(dV), "process.dV", dV, "a finite volume change (lu^3)")
    require(max_dxi > 0, "process.max_dxi", max_dxi, "a shift > 0 lu")
    K = _kernels()
    a, v0 = sums(phi, solid, device)
    if dV < 0 and -dV > v0:
        raise InputError("process.increment", dV, f"a volume change that removes at most the water present "
                         f"({v0:.6g} lu^3)", "the increment removes more water than exists")
    require(a > 1e-6 or dV == 0, "process.interface", a, "a phase field with an interface to shift",
            "no water-air interface: seed water (initial.kind = bridges/droplets) before condensing")
    v, dxi_tot, n = v0, 0.0, 0
    target = v0 + dV
    while abs(target - v) > rtol * max(abs(dV), 1.0) and n < max_sub:
        need = target - v
        dxi = need / ((4.0 / W) * a)
        lim = max_dxi
        if max_frac is not None:
            lim = min(lim, max_frac * max(v, 1.0) / ((4.0 / W) * a))
        dxi = max(-lim, min(lim, dxi))
        wp.launch(K.shift, dim=phi.shape, inputs=[phi, solid, float(4.0 / W * dxi)], device=device)
        dxi_tot += dxi
        n += 1
        a, v = sums(phi, solid, device)
        if a < 1e-9:
            break
    return {"dV_target": dV, "dV": v - v0, "d_xi": dxi_tot, "n_sub": n, "volume_before": v0, "volume_after": v}


# largest water-volume change of one sub-shift of apply_to_solver, relative to the water present (issue #5)
MAX_SHIFT_FRACTION = 0.1


def apply_to_solver(sim, dV: float, max_dxi: float = 1.0, sub_relax: int = 20,
                    max_frac: float | None = MAX_SHIFT_FRACTION) -> dict:
    """:func:`phase_shift` on a :class:`rev_sim.lbm.solver.PhaseFieldLBM` in sub-shifts of at most ``max_dxi``
    lu *and* at most ``max_frac`` of the water present, each followed by ``sub_relax`` LBM steps with a stability
    check after the first step and after the last, the populations reset to their equilibria with the new phi
    after each shift (p and u kept) and the solver's conservation reference reset. Returns ``{"dV_target", "dV",
    "n_shifts", "volume_before", "volume_after"}``.

    Why the relative bound (issue #5, docs/rev.md): a shift of d_xi lu removes (4/W) d_xi sum phi (1 - phi). On a
    resolved interface that is a thin shell of the water; on a cluster thinner than W (no bulk, phi_max < 1:
    the quadruplet's merged cluster below ~0.4 R^3 at R = 8, W = 4) almost every node is interface, and one 1 lu
    shift removed 54-66 % of the water at once. The field it leaves is far from the equilibrium profile, the
    capillary force mu grad phi acts on the gas next to it (rho ~ rho_g at the density ratio 1000), |u| reached
    0.4-0.8 lu within one step, phi undershot below -rho_g / (rho_l - rho_g) (rho <= 0) and the whole lattice went
    non-finite a few steps later. With at most 10 % per sub-shift the same increments run
    (tests/stability/test_lbm_hard_cases.py).
    The check one step after each shift is where such a failure shows first: the error then says which shift.
    ``max_frac=None``: the former bound (``max_dxi`` only).

    (All sub-shifts at once with one reset ran examples/scenes/triplet.toml but made the triplet-cycle case go
    unstable in its deep evaporation branch; sub-shifts with relaxation in between ran the recorded rows.)"""
    from rev2dike.errors import InstabilityError

    require(max_frac is None or 0.0 < max_frac <= 1.0, "process.max_frac", max_frac, "None or a fraction in (0, 1]")
    require(isinstance(sub_relax, (int, np.integer)) and sub_relax >= 1, "process.sub_relax", sub_relax,
            "an integer >= 1 (LBM steps after each sub-shift)")
    v0 = target = None
    r = None
    n = 0
    while True:
        left = dV if r is None else target - r["volume_after"]
        v_before = sim.water_volume() if r is None else r["volume_after"]
        r1 = _apply_once(sim, left, max_dxi, max_frac)
        if v0 is None:
            v0, target = r1["volume_before"], r1["volume_before"] + dV
        r = r1
        n += 1
        done = abs(target - r["volume_after"]) <= 1e-4 * max(abs(dV), 1.0) or n >= 500 or r["n_sub"] == 0
        if r["n_sub"] == 0:
            break
        # one step, then the check: the transient of a too large shift shows here first (and after the last
        # shift too, before the caller's relaxation, which checks only every check_every steps)
        after = 0
        try:
            for k in ((1, sub_relax - 1) if not done else (1,)):
                if k:
                    sim.step(k)
                    after += k
                    sim.check_stability()
        except InstabilityError as e:
            rel = (r["volume_after"] - v_before) / max(abs(v_before), 1e-30)
            raise InstabilityError(e.quantity, e.where, e.step,
                                   f"{e.detail}; {after} step(s) after phase shift {n} of this increment (Eq. 6.3, "
                                   f"d_xi = {r['d_xi']:.3g} lu, water {100 * rel:+.1f} %, max_frac = {max_frac})"
                                   ) from e
        r = dict(r, volume_after=sim.water_volume())
        if done:
            break
    return {"dV_target": dV, "dV": r["volume_after"] - v0, "n_shifts": n, "volume_before": v0,
            "volume_after": r["volume_after"]}


def _apply_once(sim, dV: float, max_dxi: float, max_frac: float | None = None) -> dict:
    r = phase_shift(sim.phi, sim.solid, dV, sim.params.W, sim.device, max_dxi=max_dxi, max_sub=1, max_frac=max_frac)
    phi = sim.phi.numpy()
    t = sim.time
    sim.set_phi(phi, p0=sim.p.numpy(), u0=sim.u.numpy())
    sim.time = t
    return r


def target_volume(S_r: float, void_volume: float) -> float:
    require(0.0 <= S_r <= 1.0, "process.target_S_r", S_r, "an S_r in [0, 1]")
    return float(S_r) * float(void_volume)


def increments(v_from: float, v_to: float, n: int) -> np.ndarray:
    """Volumes after each of ``n`` equal increments from ``v_from`` to ``v_to``."""
    require(isinstance(n, (int, np.integer)) and n >= 1, "process.increments", n, "an integer >= 1")
    return np.linspace(v_from, v_to, n + 1)[1:]


# ---------------------------------------------------------------------- moving solids: water-mass accounting
_KR = None


def _restore_kernels():
    global _KR
    if _KR is None:
        import warp as wp

        @wp.kernel
        def shift_with_populations(phi: wp.array3d(dtype=wp.float32), g: wp.array4d(dtype=wp.float32),
                                   solid: wp.array3d(dtype=wp.int32), w: wp.array(dtype=wp.float32), c: float,
                                   band: wp.array3d(dtype=wp.float32)):
            """phi += c b phi (1 - phi) (Eq. 6.3, clamped to [0, 1]) on fluid nodes (b = band[x], 1 everywhere for
            a global shift), the change added to the phase populations in proportion to their weights
            (g_i += w_i dphi), so sum_i g_i = phi still holds and the next streaming carries the corrected phi
            (the non-equilibrium part of g is kept)."""
            i, j, k = wp.tid()
            if solid[i, j, k] >= 0:
                return
            ph = phi[i, j, k]
            new = wp.clamp(ph + c * band[i, j, k] * ph * (1.0 - ph), 0.0, 1.0)
            d = new - ph
            phi[i, j, k] = new
            for q in range(g.shape[0]):
                g[q, i, j, k] = g[q, i, j, k] + w[q] * d

        @wp.kernel
        def band_sums(phi: wp.array3d(dtype=wp.float32), solid: wp.array3d(dtype=wp.int32),
                      band: wp.array3d(dtype=wp.float32), out: wp.array(dtype=wp.float64)):
            i, j, k = wp.tid()
            if solid[i, j, k] < 0:
                ph = wp.float64(phi[i, j, k])
                wp.atomic_add(out, 0, wp.float64(band[i, j, k]) * ph * (wp.float64(1.0) - ph))
                wp.atomic_add(out, 1, ph)

        @wp.kernel
        def mark_band(band: wp.array3d(dtype=wp.float32), centres: wp.array(dtype=wp.vec3),
                      radii: wp.array(dtype=wp.float32), reach: float, half: int):
            """band = 1 on the nodes within r_g + reach of grain g (periodic), one thread per bounding-box cell."""
            gi, cell = wp.tid()
            n = 2 * half + 1
            c = centres[gi]
            rr = radii[gi] + reach
            nx = band.shape[0]
            ny = band.shape[1]
            nz = band.shape[2]
            ix = int(wp.floor(c[0] + 0.5)) + cell // (n * n) - half
            iy = int(wp.floor(c[1] + 0.5)) + (cell // n) % n - half
            iz = int(wp.floor(c[2] + 0.5)) + cell % n - half
            fx = float(nx)
            fy = float(ny)
            fz = float(nz)
            dx = float(ix) - c[0]
            dy = float(iy) - c[1]
            dz = float(iz) - c[2]
            dx = dx - fx * wp.round(dx / fx)
            dy = dy - fy * wp.round(dy / fy)
            dz = dz - fz * wp.round(dz / fz)
            if dx * dx + dy * dy + dz * dz <= rr * rr:
                band[((ix % nx) + nx) % nx, ((iy % ny) + ny) % ny, ((iz % nz) + nz) % nz] = 1.0

        class K:
            pass

        K.shift_with_populations = shift_with_populations
        K.band_sums, K.mark_band = band_sums, mark_band
        _KR = K
    return _KR


def restore_volume(sim, v_target: float, rtol: float = 1e-6, max_sub: int = 8, near=None,
                   reach: float | None = None) -> dict:
    """Bring the water volume sum(phi) of ``sim`` (a :class:`rev_sim.lbm.solver.PhaseFieldLBM`) back to
    ``v_target`` lu^3 by a uniform interface shift (Eq. 6.3) applied to phi *and* the phase populations.

    Used after the solids moved (:meth:`PhaseFieldLBM.set_solids`): the nodes a grain sweeps over take their phi
    with them and the uncovered nodes are refilled from their neighbours, so sum(phi) changes by the swept
    mass; this puts it back on the interfaces (where phi (1 - phi) > 0) instead of anywhere in the bulk.
    ``near = (centres, radii)`` (lu, the grains that moved) restricts the shift to the interfaces within
    ``reach`` (default W + 2 lu) of those grains' surfaces, so the water goes back to the bridges that lost it;
    when that band holds no interface (a grain moved in dry pores) the shift is global (every interface of the
    lattice by the same d_xi). Returns ``{"volume_before", "volume_after", "dV", "d_xi", "n_sub", "local"}``.
    Refuses (InputError) when there is no interface to shift and water is missing."""
    import warp as wp

    from rev_sim.lbm.lattice import LATTICES

    K = _restore_kernels()
    dev = sim.device
    band = wp.ones(sim.phi.shape, dtype=wp.float32, device=dev)

    def bsums():
        o = wp.zeros(2, dtype=wp.float64, device=dev)
        wp.launch(K.band_sums, dim=sim.phi.shape, inputs=[sim.phi, sim.solid, band, o], device=dev)
        r = o.numpy()
        return float(r[0]), float(r[1])

    a, v0 = bsums()
    need = float(v_target) - v0
    out = {"volume_before": v0, "volume_after": v0, "dV": 0.0, "d_xi": 0.0, "n_sub": 0, "local": False}
    if abs(need) <= rtol * max(abs(v_target), 1.0):
        return out
    if near is not None and len(near[1]):
        c = np.asarray(near[0], np.float32).reshape(-1, 3)
        r = np.asarray(near[1], np.float32).reshape(-1)
        rc = float(sim.params.W + 2.0 if reach is None else reach)
        half = int(math.ceil(float(r.max()) + rc)) + 1
        band.zero_()
        wp.launch(K.mark_band, dim=(len(r), (2 * half + 1) ** 3),
                  inputs=[band, wp.array(c, dtype=wp.vec3, device=dev), wp.array(r, dtype=wp.float32, device=dev),
                          rc, half], device=dev)
        a_loc, _ = bsums()
        if a_loc > 1e-3:
            a, out["local"] = a_loc, True
        else:
            band.fill_(1.0)
    if a <= 1e-9:
        raise InputError("lbm.water", v0, "an interface to put the swept water back on",
                         f"{need:.4g} lu^3 of water displaced by moving grains and no interface left")
    lat = LATTICES[sim.params.phase_lattice]
    w = wp.array(lat.w_array().astype(np.float32), dtype=wp.float32, device=sim.device)
    W = sim.params.W
    v, dxi_tot, n = v0, 0.0, 0
    while abs(float(v_target) - v) > rtol * max(abs(v_target), 1.0) and n < max_sub and a > 1e-9:
        dxi = (float(v_target) - v) / ((4.0 / W) * a)
        dxi = max(-1.0, min(1.0, dxi))
        wp.launch(K.shift_with_populations, dim=sim.phi.shape,
                  inputs=[sim.phi, sim.g, sim.solid, w, float(4.0 / W * dxi), band], device=dev)
        dxi_tot += dxi
        n += 1
        a, v = bsums()
    out.update(volume_after=v, dV=v - v0, d_xi=dxi_tot, n_sub=n)
    return out
