"""The plate: outline, through-holes and wall-loss regions (shapely).

Everything in metres. The plate is the outline polygon minus its holes; a
wall-loss region is a polygon of reduced thickness inside it.
"""

from dataclasses import dataclass, field
from functools import cached_property
import math
import re

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from .errors import GwmapError, ScenarioError

__all__ = ["WallLoss", "Plate", "polygon_from_points", "GridSpec"]


def polygon_from_points(points, name) -> Polygon:
    """Validated shapely polygon from an (n, 2) array [m]; ``name`` is used in errors."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ScenarioError(f"{name} must be a list of [x, y] points, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ScenarioError(f"{name} has a non-finite coordinate")
    if len(p) >= 2 and np.allclose(p[0], p[-1]):
        p = p[:-1]  # a repeated first point closes the ring; shapely closes it anyway
    if len(p) < 3:
        raise ScenarioError(f"{name} needs at least 3 distinct points, got {len(p)}")
    poly = Polygon(p)
    if not poly.is_valid:  # shapely names the point in metres: "Self-intersection[0.2 0.2]"
        why = re.sub(r"\[([-+.\deE]+) ([-+.\deE]+)\]", lambda m: f" at ({float(m[1]) * 1e3:.6g}, {float(m[2]) * 1e3:.6g}) mm",
                     explain_validity(poly))  # fmt: skip
        raise ScenarioError(f"{name} is not a simple polygon ({why}); reorder the points so edges do not cross")
    if poly.area <= 0:
        raise ScenarioError(f"{name} encloses no area")
    return shapely.geometry.polygon.orient(poly, 1.0)


@dataclass(frozen=True)
class WallLoss:
    """A region of reduced thickness.

    Parameters
    ----------
    polygon : (k, 2) ndarray of float [m]
    thickness : float
        Remaining wall thickness inside the region [m].
    """

    polygon: np.ndarray
    thickness: float


@dataclass(frozen=True)
class Plate:
    """A flat plate of arbitrary in-plane shape.

    Parameters
    ----------
    outline : (n, 2) ndarray of float [m]
        Outer boundary, either orientation.
    thickness : float
        Nominal thickness [m].
    holes : tuple of (k, 2) ndarray of float [m]
        Through-holes (free boundaries).
    wall_loss : tuple of WallLoss
        Regions of reduced thickness; later regions override earlier ones.
    attachments : tuple of WallLoss
        Regions thicker than the plate: welded attachments (a stiffener, the foot of a
        square hollow section), the reference work's Fig. 2 features; they override
        wall loss where both cover a point.
    """

    outline: np.ndarray
    thickness: float
    holes: tuple = ()
    wall_loss: tuple = field(default=())
    attachments: tuple = field(default=())

    @property
    def thickness_regions(self) -> tuple:
        """Every region whose thickness differs from the plate's: wall loss, then attachments
        (the order in which :meth:`thickness_at` applies them)."""
        return tuple(self.wall_loss) + tuple(self.attachments)

    @cached_property
    def polygon(self) -> Polygon:
        """Solid region: outline minus holes."""
        shell = polygon_from_points(self.outline, "plate.outline_mm")
        holes = [polygon_from_points(h, f"plate.holes_mm[{i}]") for i, h in enumerate(self.holes)]
        poly = Polygon(shell.exterior.coords, [h.exterior.coords for h in holes])
        return poly

    @cached_property
    def _prepared(self):
        poly = self.polygon
        shapely.prepare(poly)
        return poly

    @property
    def boundary(self):
        """All free boundaries (outline and holes) as a shapely MultiLineString."""
        return self.polygon.boundary

    @property
    def bounds(self):
        """(xmin, ymin, xmax, ymax) [m]."""
        return self.polygon.bounds

    def boundary_rings(self):
        """Outline and hole rings as a list of closed (k, 2) arrays [m] (for plotting)."""
        poly = self.polygon
        rings = [np.asarray(poly.exterior.coords)]
        rings += [np.asarray(r.coords) for r in poly.interiors]
        return rings

    def contains(self, points):
        """Whether points [m], shape (..., 2), lie on the solid plate (inside, not in a hole)."""
        p = np.asarray(points, dtype=float)
        return shapely.contains_xy(self._prepared, p[..., 0], p[..., 1])

    def thickness_at(self, points):
        """Thickness [m] at points (..., 2); 0 off the plate."""
        p = np.asarray(points, dtype=float)
        d = np.where(self.contains(p), self.thickness, 0.0)
        for region in self.thickness_regions:
            poly = Polygon(region.polygon)
            inside = shapely.contains_xy(poly, p[..., 0], p[..., 1]) & (d > 0)
            d = np.where(inside, region.thickness, d)
        return d

    def rasterise(self, grid):
        """Thickness map on a grid, sampled at cell centres.

        Parameters
        ----------
        grid : gwmap.mapping.grid.GridSpec

        Returns
        -------
        (ny, nx) ndarray of float
            Thickness [m]; 0 where the cell centre is off the plate (void).
        """
        return self.thickness_at(grid.cell_centres())

    def ray_distances(self, origins, angles):
        """Distance from each origin along its direction to the first free boundary.

        These are the reference ranges of ``range_fit_nmse`` (DESIGN.md section 4).

        Parameters
        ----------
        origins : (m, 2) array_like of float [m]
        angles : (m,) array_like of float [rad]

        Returns
        -------
        (m,) ndarray of float [m]; NaN for origins off the plate.
        """
        o = np.atleast_2d(np.asarray(origins, dtype=float))
        a = np.atleast_1d(np.asarray(angles, dtype=float))
        xmin, ymin, xmax, ymax = self.bounds
        reach = 2.0 * math.hypot(xmax - xmin, ymax - ymin) + 1.0
        ends = o + reach * np.stack([np.cos(a), np.sin(a)], axis=-1)
        rays = shapely.linestrings(np.stack([o, ends], axis=1))
        hits = shapely.intersection(rays, self.boundary)
        out = np.full(len(o), np.nan)
        inside = self.contains(o)
        for i in np.nonzero(inside)[0]:
            g = hits[i]
            if g.is_empty:
                continue
            pts = shapely.get_coordinates(g)
            if len(pts):
                out[i] = float(np.min(np.hypot(pts[:, 0] - o[i, 0], pts[:, 1] - o[i, 1])))
        return out

    def footprint_inside(self, centre, angle, half_length, half_width) -> bool:
        """Whether a rectangle (the EMAT footprint) lies on the solid plate.

        Parameters
        ----------
        centre : (2,) [m]; angle : axis direction [rad];
        half_length, half_width : half extents along and across the axis [m].
        """
        c = np.asarray(centre, dtype=float)
        ax = np.array([math.cos(angle), math.sin(angle)])
        nr = np.array([-ax[1], ax[0]])
        corners = [c + sa * half_length * ax + sw * half_width * nr for sa, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        return bool(self._prepared.contains(Polygon(corners)))

    def transformed(self, rotation, translation):
        """The same plate rotated by ``rotation`` [rad] about the origin, then translated [m]."""
        c, s = math.cos(rotation), math.sin(rotation)
        R = np.array([[c, -s], [s, c]])
        t = np.asarray(translation, dtype=float)

        def tf(p):
            return np.asarray(p, dtype=float) @ R.T + t

        return Plate(
            outline=tf(self.outline),
            thickness=self.thickness,
            holes=tuple(tf(h) for h in self.holes),
            wall_loss=tuple(WallLoss(tf(w.polygon), w.thickness) for w in self.wall_loss),
            attachments=tuple(WallLoss(tf(w.polygon), w.thickness) for w in self.attachments),
        )


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a regular grid.

    Parameters
    ----------
    origin : (float, float)
        Lower-left corner (x0, y0) of cell [0, 0] [m].
    resolution : float
        Cell size [m].
    shape : (int, int)
        (ny, nx).
    """

    origin: tuple
    resolution: float
    shape: tuple

    def __post_init__(self):
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise GwmapError(f"grid resolution={self.resolution!r} must be positive")
        ny, nx = self.shape
        if ny < 1 or nx < 1:
            raise GwmapError(f"grid shape={self.shape!r} must have at least one cell")
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "shape", (int(ny), int(nx)))

    @classmethod
    def covering(cls, xmin, ymin, xmax, ymax, resolution, margin=0.0):
        """Smallest grid of the given resolution covering a box [m], grown by ``margin``."""
        x0, y0 = xmin - margin, ymin - margin
        nx = max(1, int(math.ceil((xmax + margin - x0) / resolution - 1e-9)))
        ny = max(1, int(math.ceil((ymax + margin - y0) / resolution - 1e-9)))
        return cls((x0, y0), resolution, (ny, nx))

    @property
    def extent(self):
        """(xmin, xmax, ymin, ymax) [m], as matplotlib's ``imshow(extent=...)`` wants."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.resolution, y0, y0 + ny * self.resolution)

    def x_centres(self):
        """(nx,) cell-centre x [m]."""
        return self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution

    def y_centres(self):
        """(ny,) cell-centre y [m]."""
        return self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution

    def cell_centres(self):
        """(ny, nx, 2) cell-centre coordinates [m]."""
        xx, yy = np.meshgrid(self.x_centres(), self.y_centres())
        return np.stack([xx, yy], axis=-1)

    def index_of(self, points):
        """Integer cell index ``(iy, ix)`` of points [m], shape (..., 2) -> two (...,) arrays.

        Points outside the grid get indices outside [0, n).
        """
        p = np.asarray(points, dtype=float)
        ix = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return iy, ix
