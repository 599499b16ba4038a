"""Parametric 2D dike cross-sections and slopes (gmsh OCC), with physical groups for every zone and boundary.

Coordinates (SI, metres): x horizontal, water side on the left (small x), land side on the right; y up, ground
level y = 0 at both toes, the foundation below it (down to y = -foundation_depth).

Zones (cell tags) and boundaries (facet tags) are fixed integers, shared with the seepage solver::

    embankment 1, foundation 2, core 3, cover 4, drain 5
    water_slope 11 (outer slope, incl. the cover surface), crest 12, land_slope 13 (incl. a berm),
    land_surface 14 (ground on the land side of the toe), water_surface 15 (ground on the water side),
    base 16, left 17 (water-side lateral foundation boundary), right 18 (land-side lateral boundary)

Two builders: :func:`build_dike` (a :class:`DikeGeometry`: crest, height, two slopes, optional land-side berm,
foundation layer, optional clay core, water-side cover layer, land-side toe drain) and :func:`build_slope`
(a single slope on a rigid base or a foundation: Griffiths & Lane 1999, the suction-strength case).
Both refine the mesh near the slopes (gmsh Distance + Threshold fields) and are converted with
``dolfinx.io.gmsh.model_to_mesh`` by :func:`to_dolfinx`; :func:`write_msh` writes the ``.msh`` file.

Bad geometry (a custom outline that does not close or crosses itself, a berm or core that does not fit, a
foundation shorter than the dike footprint) raises :class:`rev2dike.errors.InputError` before gmsh runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rev2dike.errors import InputError, require

MAX_HEIGHT_M = 100.0   # sanity bound on the dike height (m): catches a file written in mm

ZONES = {"embankment": 1, "foundation": 2, "core": 3, "cover": 4, "drain": 5}
BOUNDARIES = {"water_slope": 11, "crest": 12, "land_slope": 13, "land_surface": 14, "water_surface": 15,
              "base": 16, "left": 17, "right": 18}
ZONE_NAMES = {v: k for k, v in ZONES.items()}
BOUNDARY_NAMES = {v: k for k, v in BOUNDARIES.items()}


@dataclass
class DikeGeometry:
    """A dike cross-section (all lengths in m; slopes as horizontal:vertical ratios ``n`` = cot(beta)).

    ``outline`` (optional) replaces the trapezoid by a user polygon [[x, y], ...] of the embankment; it must be
    closed (last point equal to the first), not cross itself, and sit on y = 0 with its lowest edge.
    """

    height: float = 5.0
    crest_width: float = 4.0
    slope_water: float = 3.0
    slope_land: float = 2.5
    berm_width: float = 0.0          # land-side berm (0 = none)
    berm_height: float = 0.0         # height of the berm above ground
    foundation_depth: float = 5.0    # 0 = the dike sits on a rigid base
    foundation_extent_water: float = 15.0  # foundation beyond the water-side toe
    foundation_extent_land: float = 15.0   # foundation beyond the land-side toe
    core_top_width: float = 0.0      # clay core under the crest (0 = none)
    core_height: float = 0.0
    core_slope: float = 0.5          # core side slopes (H:V)
    cover_thickness: float = 0.0     # water-side cover layer thickness, normal to the slope (0 = none)
    drain_width: float = 0.0         # land-side toe drain (0 = none)
    drain_height: float = 0.0
    h_fine: float = 0.4              # mesh size at the slopes and crest
    h_coarse: float = 2.0            # mesh size far from them
    outline: list | None = None

    # derived x positions
    @property
    def x_crest_water(self) -> float:
        return self.slope_water * self.height

    @property
    def x_crest_land(self) -> float:
        return self.x_crest_water + self.crest_width

    @property
    def x_toe_land(self) -> float:
        if self.outline is not None:
            return max(p[0] for p in self.outline if abs(p[1]) < 1e-9)
        return self.x_crest_land + self.slope_land * self.height + self.berm_width

    @property
    def x_toe_water(self) -> float:
        if self.outline is not None:
            return min(p[0] for p in self.outline if abs(p[1]) < 1e-9)
        return 0.0

    @property
    def crest_level(self) -> float:
        if self.outline is not None:
            return max(p[1] for p in self.outline)
        return self.height

    def embankment_polygon(self) -> list[tuple[float, float]]:
        """The embankment outline, counter-clockwise, without the repeated closing point."""
        if self.outline is not None:
            return [tuple(map(float, p)) for p in self.outline[:-1]]
        H, nl = self.height, self.slope_land
        pts = [(0.0, 0.0), (self.x_toe_land, 0.0)]
        if self.berm_width > 0:
            hb = self.berm_height
            xb_out = self.x_toe_land - nl * hb            # berm outer edge
            pts += [(xb_out, hb), (xb_out - self.berm_width, hb)]
        pts += [(self.x_crest_land, H), (self.x_crest_water, H)]
        return pts

    def validate(self, prefix: str = "geometry") -> None:
        """Raise InputError for a geometry that cannot be built (before gmsh runs)."""
        for name in ("height", "crest_width", "slope_water", "slope_land", "h_fine", "h_coarse"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, f"{prefix}.{name}", v,
                    "a finite number > 0")
        for name in ("berm_width", "berm_height", "foundation_depth", "foundation_extent_water",
                     "foundation_extent_land", "core_top_width", "core_height", "core_slope", "cover_thickness",
                     "drain_width", "drain_height"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, f"{prefix}.{name}", v,
                    "a finite number >= 0")
        require(self.h_fine <= self.h_coarse, f"{prefix}.h_fine", self.h_fine, f"<= h_coarse = {self.h_coarse}")
        if self.outline is not None:
            _check_outline(self.outline, f"{prefix}.outline")
        H = self.crest_level
        # lengths are metres: the highest river and sea dikes are ~15-30 m; 1000x that is a file written in mm
        require(H <= MAX_HEIGHT_M, f"{prefix}.{'outline' if self.outline is not None else 'height'}", H,
                f"a dike height in metres, <= {MAX_HEIGHT_M:g} m", "inconsistent units? lengths are in m, not mm")
        require(self.h_fine <= H / 4, f"{prefix}.h_fine", self.h_fine, f"<= height/4 = {H / 4:g} m")
        if self.berm_width > 0:
            require(0 < self.berm_height < self.height, f"{prefix}.berm_height", self.berm_height,
                    f"0 < berm_height < height = {self.height} when berm_width > 0")
        if self.core_top_width > 0 or self.core_height > 0:
            require(0 < self.core_height <= H, f"{prefix}.core_height", self.core_height,
                    f"0 < core_height <= crest level {H}")
            xc = 0.5 * (self.x_crest_water + self.x_crest_land) if self.outline is None else \
                0.5 * (self.x_toe_water + self.x_toe_land)
            half_bot = 0.5 * self.core_top_width + self.core_slope * self.core_height
            # the core must stay inside the embankment: check its corners
            poly = self.embankment_polygon()
            for pt in ((xc - half_bot, 1e-6), (xc + half_bot, 1e-6),
                       (xc - 0.5 * self.core_top_width, self.core_height - 1e-6),
                       (xc + 0.5 * self.core_top_width, self.core_height - 1e-6)):
                require(_inside(poly, pt), f"{prefix}.core_top_width", self.core_top_width,
                        "a core (top width, height, side slope) that fits inside the embankment",
                        hint=f"corner {pt[0]:.2f}, {pt[1]:.2f} m is outside")
        if self.cover_thickness > 0:
            require(self.outline is None, f"{prefix}.cover_thickness", self.cover_thickness,
                    "0 with a custom outline (the cover follows the parametric water slope)")
            nw = self.slope_water
            require(self.cover_thickness < 0.5 * min(self.height / math.sqrt(1 + nw * nw) * nw, self.crest_width),
                    f"{prefix}.cover_thickness", self.cover_thickness,
                    "a thickness well below the slope height and crest width")
        if self.drain_width > 0 or self.drain_height > 0:
            require(self.drain_width > 0 and 0 < self.drain_height < 0.5 * H, f"{prefix}.drain_height",
                    self.drain_height, f"0 < drain_height < height/2 = {H / 2:g} with drain_width > 0")
            require(self.outline is None, f"{prefix}.drain_width", self.drain_width,
                    "0 with a custom outline (the drain follows the parametric land slope)")
            if self.berm_width > 0:
                require(self.drain_height < self.berm_height, f"{prefix}.drain_height", self.drain_height,
                        f"< berm_height = {self.berm_height}")
            require(self.drain_width < self.x_toe_land - self.x_toe_water, f"{prefix}.drain_width",
                    self.drain_width, "narrower than the dike base")
        if self.foundation_depth > 0:
            require(self.foundation_extent_water >= self.height, f"{prefix}.foundation_extent_water",
                    self.foundation_extent_water, f">= height ({self.crest_level} m) so the boundary does not "
                    "constrain the failure mechanism")
            require(self.foundation_extent_land >= self.height, f"{prefix}.foundation_extent_land",
                    self.foundation_extent_land, f">= height ({self.crest_level} m)")


def _segments_cross(p1, p2, p3, p4) -> bool:
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = orient(p3, p4, p1), orient(p3, p4, p2)
    d3, d4 = orient(p1, p2, p3), orient(p1, p2, p4)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def _check_outline(outline, field: str) -> None:
    ok = isinstance(outline, (list, tuple)) and all(
        isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(v, (int, float)) for v in p) for p in outline)
    require(ok, field, outline, "a list of [x, y] points in metres")
    require(len(outline) >= 4, field, f"{len(outline)} points", "at least 3 distinct points plus the closing point")
    first, last = outline[0], outline[-1]
    require(math.hypot(first[0] - last[0], first[1] - last[1]) < 1e-9, field,
            f"first point {list(first)} != last point {list(last)}",
            "a closed outline (repeat the first point at the end)", hint="the geometry does not close")
    pts = [tuple(map(float, p)) for p in outline[:-1]]
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        require(math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-9, field, f"repeated point {list(a)}",
                "distinct consecutive points")
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            c, d = pts[j], pts[(j + 1) % n]
            require(not _segments_cross(a, b, c, d), field, f"edges {i} and {j} cross",
                    "a simple polygon (edges must not cross)")
    area = 0.5 * sum(pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n))
    require(area > 0, field, f"signed area {area:.3g} m^2", "a counter-clockwise outline with positive area")
    ys = [p[1] for p in pts]
    require(abs(min(ys)) < 1e-9, field, f"lowest y = {min(ys)}", "an outline whose base lies on y = 0")
    base = [p for p in pts if abs(p[1]) < 1e-9]
    require(len(base) >= 2, field, outline, "a base edge on y = 0 (two points at y = 0)")


def _inside(poly, pt) -> bool:
    from matplotlib.path import Path as MPath

    return bool(MPath(np.asarray(poly)).contains_point(pt))


# --------------------------------------------------------------------------------------------- gmsh builders

def _gmsh_init(verbose: bool = False):
    import gmsh

    if not gmsh.isInitialized():
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 1 if verbose else 0)
    gmsh.model.add("rev2dike")
    return gmsh


def _polygon(gmsh, pts) -> int:
    occ = gmsh.model.occ
    tags = [occ.addPoint(x, y, 0.0) for x, y in pts]
    lines = [occ.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
    loop = occ.addCurveLoop(lines)
    return occ.addPlaneSurface([loop])


def _finish(gmsh, zone_polys: list[tuple[str, list]], classify_curve, slope_curves_pred, h_fine: float,
            h_coarse: float, refine_dist: float, order: int = 1):
    """Fragment the zone polygons, tag zones and boundaries, refine near the slopes and mesh (2D)."""
    occ = gmsh.model.occ
    surfs = [(2, _polygon(gmsh, pts)) for _, pts in zone_polys]
    owner: dict[int, int] = {}  # output surface -> index of the highest-priority input polygon holding it
    if len(surfs) > 1:
        _, out_map = occ.fragment(surfs[:1], surfs[1:])
        for i, pieces in enumerate(out_map):
            for dim, tag in pieces:
                owner[tag] = max(owner.get(tag, -1), i)
    else:
        owner[surfs[0][1]] = 0
    occ.synchronize()
    by_zone: dict[int, list[int]] = {}
    for dim, tag in gmsh.model.getEntities(2):
        if tag not in owner:
            cx, cy, _ = occ.getCenterOfMass(dim, tag)
            raise InputError("geometry", f"surface at ({cx:.2f}, {cy:.2f})", "zones that cover the section")
        by_zone.setdefault(ZONES[zone_polys[owner[tag]][0]], []).append(tag)
    for ztag, tags in sorted(by_zone.items()):
        gmsh.model.addPhysicalGroup(2, tags, ztag, name=ZONE_NAMES[ztag])
    # outer boundary curves
    bnd = gmsh.model.getBoundary(gmsh.model.getEntities(2), combined=True, oriented=False)
    by_bnd: dict[int, list[int]] = {}
    slope_curves = []
    for dim, tag in bnd:
        tag = abs(tag)
        x0, y0, x1, y1 = _curve_ends(gmsh, tag)
        name = classify_curve(x0, y0, x1, y1)
        by_bnd.setdefault(BOUNDARIES[name], []).append(tag)
        if slope_curves_pred(name):
            slope_curves.append(tag)
    for btag, tags in sorted(by_bnd.items()):
        gmsh.model.addPhysicalGroup(1, tags, btag, name=BOUNDARY_NAMES[btag])
    # refinement near the slopes and crest
    f_dist = gmsh.model.mesh.field.add("Distance")
    gmsh.model.mesh.field.setNumbers(f_dist, "CurvesList", slope_curves)
    gmsh.model.mesh.field.setNumber(f_dist, "Sampling", 200)
    f_thr = gmsh.model.mesh.field.add("Threshold")
    gmsh.model.mesh.field.setNumber(f_thr, "InField", f_dist)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMin", h_fine)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMax", h_coarse)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMin", 0.0)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMax", refine_dist)
    gmsh.model.mesh.field.setAsBackgroundMesh(f_thr)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay: well-shaped triangles
    gmsh.model.mesh.generate(2)
    if order > 1:
        gmsh.model.mesh.setOrder(order)
    return gmsh.model


def _curve_ends(gmsh, tag):
    (_, a), (_, b) = gmsh.model.getBoundary([(1, tag)], oriented=False)
    xa = gmsh.model.getValue(0, abs(a), [])
    xb = gmsh.model.getValue(0, abs(b), [])
    return xa[0], xa[1], xb[0], xb[1]


def build_dike(g: DikeGeometry, verbose: bool = False):
    """Build the gmsh model of a dike section (see the module docstring for tags). Returns ``gmsh.model``."""
    g.validate()
    gmsh = _gmsh_init(verbose)
    emb = g.embankment_polygon()
    H = g.crest_level
    xw, xl = g.x_toe_water, g.x_toe_land
    zones: list[tuple[str, list]] = []
    D = g.foundation_depth
    x_left = xw - g.foundation_extent_water if D > 0 else xw
    x_right = xl + g.foundation_extent_land if D > 0 else xl
    if D > 0:
        zones.append(("foundation", [(x_left, -D), (x_right, -D), (x_right, 0.0), (xl, 0.0), (xw, 0.0),
                                     (x_left, 0.0)]))
    zones.append(("embankment", emb))
    if g.cover_thickness > 0:
        t, nw = g.cover_thickness, g.slope_water
        L = math.hypot(nw, 1.0)
        # band between the slope and its offset, clipped at the ground and at the crest
        x_in_toe = t * L  # the offset line meets y = 0 at x = t / sin(beta)
        x_in_top = g.x_crest_water + t * L
        zones.append(("cover", [(0.0, 0.0), (x_in_toe, 0.0), (x_in_top, H), (g.x_crest_water, H)]))
    if g.core_height > 0:
        xc = 0.5 * (g.x_crest_water + g.x_crest_land) if g.outline is None else 0.5 * (xw + xl)
        b2, hb = 0.5 * g.core_top_width, g.core_height
        half_bot = b2 + g.core_slope * hb
        zones.append(("core", [(xc - half_bot, 0.0), (xc + half_bot, 0.0), (xc + b2, hb), (xc - b2, hb)]))
    if g.drain_width > 0:
        nl, hd, wd = g.slope_land, g.drain_height, g.drain_width
        if wd >= nl * hd:
            zones.append(("drain", [(xl - wd, 0.0), (xl, 0.0), (xl - nl * hd, hd), (xl - wd, hd)]))
        else:
            zones.append(("drain", [(xl - wd, 0.0), (xl, 0.0), (xl - wd, wd / nl)]))
    x_cw, x_cl = (g.x_crest_water, g.x_crest_land) if g.outline is None else (None, None)
    eps = 1e-6

    def classify(x0, y0, x1, y1):
        xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        if D > 0 and abs(ym + D) < eps:
            return "base"
        if D > 0 and abs(xm - x_left) < eps and abs(x0 - x1) < eps:
            return "left"
        if D > 0 and abs(xm - x_right) < eps and abs(x0 - x1) < eps:
            return "right"
        if abs(y0) < eps and abs(y1) < eps:
            if D == 0:
                return "base"
            return "water_surface" if xm <= xw + eps else "land_surface"
        if abs(y0 - H) < eps and abs(y1 - H) < eps:
            return "crest"
        # on the embankment's sloping outline: water side left of the crest centre
        xcen = 0.5 * (x_cw + x_cl) if x_cw is not None else 0.5 * (xw + xl)
        return "water_slope" if xm < xcen else "land_slope"

    return _finish(gmsh, zones, classify, lambda n: n in ("water_slope", "crest", "land_slope"),
                   g.h_fine, g.h_coarse, refine_dist=max(H, 3 * g.h_coarse))


@dataclass
class SlopeGeometry:
    """A single slope: height H, ratio n (H:V), crest length behind the top edge, optional foundation.

    With ``foundation_depth = 0`` (Griffiths & Lane's depth factor D = 1) the toe sits on the rigid base.
    Tags: embankment 1 (and foundation 2), water_slope 11 (the slope face), crest 12, water_surface 15 (ground
    in front of the toe), base 16, left 17, right 18.
    """

    height: float = 10.0
    ratio: float = 2.0
    crest_length: float = 15.0
    toe_length: float = 10.0
    foundation_depth: float = 0.0
    h_fine: float = 0.5
    h_coarse: float = 1.5
    refine_dist: float = 6.0

    def validate(self, prefix="slope"):
        for name in ("height", "ratio", "crest_length", "h_fine", "h_coarse", "refine_dist"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0, f"{prefix}.{name}", v, "a finite number > 0")
        require(self.foundation_depth >= 0, f"{prefix}.foundation_depth", self.foundation_depth, ">= 0")
        require(self.toe_length >= 0, f"{prefix}.toe_length", self.toe_length, ">= 0")
        require(self.h_fine <= self.h_coarse, f"{prefix}.h_fine", self.h_fine, "<= h_coarse")


def build_slope(s: SlopeGeometry, verbose: bool = False):
    """Build the gmsh model of a single slope (toe at x = 0 on y = 0, crest at y = H). Returns ``gmsh.model``."""
    s.validate()
    gmsh = _gmsh_init(verbose)
    H, n, D = s.height, s.ratio, s.foundation_depth
    xc = n * H
    xr = xc + s.crest_length
    if D > 0:
        xl = -s.toe_length
        zones = [("foundation", [(xl, -D), (xr, -D), (xr, 0.0), (0.0, 0.0), (xl, 0.0)]),
                 ("embankment", [(0.0, 0.0), (xr, 0.0), (xr, H), (xc, H)])]
    else:
        xl = 0.0
        zones = [("embankment", [(0.0, 0.0), (xr, 0.0), (xr, H), (xc, H)])]
    eps = 1e-6

    def classify(x0, y0, x1, y1):
        xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        if abs(y0 - y1) < eps and abs(ym - (-D if D > 0 else 0.0)) < eps:
            return "base"
        if abs(x0 - x1) < eps and abs(xm - xr) < eps:
            return "right"
        if abs(x0 - x1) < eps and abs(xm - xl) < eps:
            return "left"
        if abs(y0) < eps and abs(y1) < eps:
            return "water_surface"
        if abs(y0 - H) < eps and abs(y1 - H) < eps:
            return "crest"
        return "water_slope"

    return _finish(gmsh, zones, classify, lambda nm: nm in ("water_slope", "crest", "water_surface"),
                   s.h_fine, s.h_coarse, refine_dist=s.refine_dist)


@dataclass
class MeshBundle:
    """A DOLFINx mesh with its cell tags (zones) and facet tags (boundaries)."""

    mesh: object
    cell_tags: object
    facet_tags: object
    zones: dict = field(default_factory=lambda: dict(ZONES))
    boundaries: dict = field(default_factory=lambda: dict(BOUNDARIES))

    @property
    def num_cells_global(self) -> int:
        im = self.mesh.topology.index_map(self.mesh.topology.dim)
        return int(im.size_global)


def to_dolfinx(model, comm=None) -> MeshBundle:
    """Convert the current gmsh model (built on rank 0) to a distributed DOLFINx mesh; finalises gmsh."""
    import dike_fem._dolfinx  # noqa: F401
    from mpi4py import MPI

    import dolfinx.io.gmsh as dgmsh

    comm = comm or MPI.COMM_WORLD
    data = dgmsh.model_to_mesh(model, comm, 0, gdim=2)
    return MeshBundle(data.mesh, data.cell_tags, data.facet_tags)


def mesh_from_builder(builder, geom, comm=None, msh_path: str | Path | None = None) -> MeshBundle:
    """Build on rank 0 (other ranks only receive), optionally write the .msh, convert, finalise gmsh."""
    import dike_fem._dolfinx  # noqa: F401
    from mpi4py import MPI

    import gmsh

    comm = comm or MPI.COMM_WORLD
    err = None
    if comm.rank == 0:
        try:
            builder(geom)
            if msh_path is not None:
                Path(msh_path).parent.mkdir(parents=True, exist_ok=True)
                gmsh.write(str(msh_path))
        except InputError as e:
            err = e
    err = comm.bcast(err, root=0)
    if err is not None:
        if comm.rank == 0 and gmsh.isInitialized():
            gmsh.finalize()
        raise err
    if comm.rank != 0:
        if not gmsh.isInitialized():
            gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("empty")
    try:
        return to_dolfinx(gmsh.model, comm)
    finally:
        gmsh.finalize()


def read_msh(path: str | Path, comm=None) -> MeshBundle:
    """Read a .msh written by :func:`write_msh` / the builders (physical groups become the tags)."""
    import dike_fem._dolfinx  # noqa: F401
    from mpi4py import MPI

    import dolfinx.io.gmsh as dgmsh

    comm = comm or MPI.COMM_WORLD
    require(Path(path).is_file(), "mesh", str(path), "an existing .msh file")
    data = dgmsh.read_from_msh(str(path), comm, 0, gdim=2)
    return MeshBundle(data.mesh, data.cell_tags, data.facet_tags)
