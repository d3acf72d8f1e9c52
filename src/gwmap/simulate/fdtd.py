"""Full-wave solver of one SH_n mode in a plate of arbitrary in-plane shape.

Equation (energy-consistent plate form, DESIGN.md section 3), thickness d(x, y):

    rho d u_tt = div(mu d grad u) - mu (n pi)^2 / d * u + f(x, y, t)

With constant d this is the Klein-Gordon equation whose dispersion is exactly
that of SH_n. Free edges and holes are zero-flux faces; where d is below the
cutoff thickness the mode is evanescent, so a deep wall-loss region reflects.

Discretisation
--------------
* Space: 4th-order staggered differences D = (1, -27, 27, -1)/(24 h) between
  cell centres and faces; the flux form L u = -D^T (mu d) D u is symmetric, so
  the discrete energy is conserved for any shape. Near a free face the stencil
  would reach into the void; there u is mirrored across the face (a Neumann
  image, as in the stress-imaging of Levander 1988), which keeps L = -D^T A D.
* Time: leapfrog at ``cfl`` (default 0.9) of the stability bound, which is
  computed for the actual operator by power iteration. Its time dispersion is
  removed exactly by :mod:`~gwmap.simulate.time_dispersion`, so the accuracy
  is set by the spatial stencil alone.
* Cell size: ``lambda / 13`` by default. At that size the 4th-order stencil's
  phase-velocity error for SH1 in 10 mm steel at 227 kHz is below 0.03% and its
  group-velocity error below 0.15% (axis) and 0.07% (diagonal), i.e. a phase
  error far under 0.5% over 1 m (from the exact discrete dispersion relation;
  measured in tests/test_fdtd.py from simulated echoes).

Memory: u^{n-1}, u^n, two face coefficients, 1/(rho d) and the mass term, all
float32: 24 bytes per cell (the fluxes live in a 4-row ring inside the kernel).

The grid is either the whole plate's or a window cut out of the plate's lattice
(:mod:`gwmap.simulate.window`): :func:`plate_lattice` lays the cells,
:func:`grid_coefficients` turns any block of thickness values into the same
coefficients, and the source and receiver weights are computed on the lattice and
shifted, so a window's cells are the whole plate's.

The EMAT enters as line forces across its axis at the row boundaries (the axial
derivative of the alternating row pattern, see PPMEmat.source_lines), spread
bilinearly onto cell centres so the source does not jump with sub-cell position;
receivers average u bilinearly along their lines.
"""

from dataclasses import dataclass
from functools import cached_property
import math

import numpy as np

from ..errors import SimulationError
from ..geometry import GridSpec
from ..physics import wavelength
from .fdtd_kernel import apply_operator, boundary_corrections, run_leapfrog

__all__ = ["FdtdGrid", "build_grid", "plate_lattice", "grid_coefficients", "grid_orientation", "line_weights", "simulate_emat",
           "default_cell_size", "MAX_GRID_CELLS", "PAD_CELLS"]

_PAD = 3  # void cells around the plate: the stencil reaches two cells
PAD_CELLS = _PAD

#: cells of a whole-plate grid (24 bytes each, plus the set-up's float64 temporaries);
#: a larger plate runs on per-frame windows (:mod:`gwmap.simulate.window`) or not at all
MAX_GRID_CELLS = 60_000_000


def default_cell_size(mode, frequency, thickness, shear_velocity, cells_per_wavelength=13.0):
    """Cell size [m]: the wavelength at ``frequency`` over ``cells_per_wavelength``."""
    return wavelength(mode, frequency, thickness, shear_velocity) / cells_per_wavelength


@dataclass(frozen=True)
class FdtdGrid:
    """Discretised plate: coefficients on a padded grid and the time step.

    Attributes
    ----------
    grid : GridSpec  cell geometry (includes the void padding)
    ax : (ny, nx+1) float32  mu*d on x faces [N/m], 0 on faces touching void
    ay : (ny+1, nx) float32  mu*d on y faces [N/m]
    irhod : (ny, nx) float32  1/(rho d) [m^2/kg], 0 in void
    mass : (ny, nx) float32   mu (n pi)^2 / d [N/m^3]
    dt : float  time step [s]
    rotation : float  angle [rad] of the grid's x axis from the world's; ``grid``
        lies in that frame (world coordinates rotated by -rotation about the origin)
    lattice : GridSpec or None  the whole plate's grid when this one is a window cut
        out of it (:mod:`gwmap.simulate.window`); None: ``grid`` is the whole plate
    offset : (int, int)  (j0, i0), cell [0, 0] of ``grid`` in ``lattice``
    """

    grid: GridSpec
    ax: np.ndarray
    ay: np.ndarray
    irhod: np.ndarray
    mass: np.ndarray
    dt: float
    rotation: float = 0.0
    lattice: GridSpec = None
    offset: tuple = (0, 0)

    def to_grid_frame(self, points):
        """World points [m] (..., 2) in the grid's frame (..., 2)."""
        p = np.asarray(points, dtype=float)
        if self.rotation == 0.0:
            return p
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        return p @ np.array([[c, s], [-s, c]]).T

    @cached_property
    def kernel_lists(self):
        """Mirror-boundary correction lists of the kernel (see fdtd_kernel), float32."""
        arrs = boundary_corrections(self.ax, self.ay, self.irhod, 1.0 / (24.0 * self.h)).arrays
        return tuple(a.astype(np.float32) if a.dtype.kind == "f" else a for a in arrs)

    @property
    def h(self) -> float:
        return self.grid.resolution

    @property
    def nbytes_per_cell(self) -> float:
        """Bytes of fields and coefficients per cell: u^{n-1}, u^n, both face
        coefficients, 1/(rho d) and the mass term (the kernel's flux rows are a
        few rows of scratch, not a field)."""
        n = self.irhod.size
        fields = 2 * n * 4
        coeff = self.ax.nbytes + self.ay.nbytes + self.irhod.nbytes + self.mass.nbytes
        return (fields + coeff) / n


def grid_orientation(outline) -> float:
    """Angle [rad] in (-pi/4, pi/4] of the grid that fits a plate outline best: the
    length-weighted mean edge direction modulo 90 deg, arg(sum L_i z_i^4) / 4 for
    unit edge directions z_i (0 exactly for an axis-aligned outline; 0 when no
    direction dominates, e.g. a regular octagon).

    It turns with the outline, so a grid built in that frame moves with a rotated
    scenario (rotation invariance by construction), and a rectangular plate at
    any angle gets edges on cell faces instead of staircases.

    Parameters
    ----------
    outline : (n, 2) ndarray of float [m]
    """
    p = np.asarray(outline, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    L = np.hypot(e[:, 0], e[:, 1])
    ok = L > 0
    z = (e[ok, 0] + 1j * e[ok, 1]) / L[ok]
    z2 = z * z  # powers by products: exact for the unit vectors of axis-aligned edges
    total = np.sum(L[ok] * z2 * z2)
    if abs(total) <= 1e-6 * np.sum(L):
        return 0.0
    a = float(np.angle(total)) / 4.0
    return 0.0 if abs(a) < 1e-12 else a


def plate_lattice(plate, cell_size, bounds=None, rotation=None):
    """The cells :func:`build_grid` lays over a plate, without rasterising it.

    Parameters
    ----------
    plate : gwmap.geometry.Plate
    cell_size : float  h asked for [m] (the lattice's is never coarser)
    bounds : (xmin, ymin, xmax, ymax) or None
        Region to grid [m], in the grid's frame; default the plate's bounding box there.
    rotation : float or None
        Grid frame angle [rad]; default :func:`grid_orientation` of the outline.

    Returns
    -------
    grid : GridSpec  the padded lattice, in the grid's frame
    rotation : float [rad]
    plate : gwmap.geometry.Plate  the plate in the grid's frame
    """
    rotation = grid_orientation(plate.outline) if rotation is None else float(rotation)
    if rotation != 0.0:
        plate = plate.transformed(-rotation, (0.0, 0.0))
    xmin, ymin, xmax, ymax = plate.bounds if bounds is None else bounds
    # a whole number of cells across the plate's larger extent (never coarser
    # than asked; symmetric in x and y so a 90-degree turn keeps h): with the
    # centring below, the extreme edges of that extent lie on cell faces
    span = max(xmax - xmin, ymax - ymin)
    h = span / math.ceil(span / float(cell_size) - 1e-9) if span > 0 else float(cell_size)
    # centre the cells on the plate's bounding box: translating the whole
    # scenario, or turning it by a multiple of 90 deg about any point, then
    # moves the grid with it, so the results do not change
    nx = int(math.ceil((xmax - xmin) / h - 1e-9)) + 2 * _PAD
    ny = int(math.ceil((ymax - ymin) / h - 1e-9)) + 2 * _PAD
    x0 = 0.5 * (xmin + xmax) - 0.5 * nx * h
    y0 = 0.5 * (ymin + ymax) - 0.5 * ny * h
    return GridSpec((x0, y0), h, (ny, nx)), rotation, plate


def grid_coefficients(d, material, mode_order):
    """Face and cell coefficients of a thickness map whose outer ``_PAD`` cells are void.

    Every value depends only on the thickness of the cell and its face
    neighbours, so a window cut out of a plate's thickness map gets the very
    bits of the whole plate's arrays there (:mod:`gwmap.simulate.window`).

    Parameters
    ----------
    d : (ny, nx) ndarray of float  thickness [m], 0 in void; its border is set void here
    material : gwmap.physics.Material
    mode_order : int  SH mode n

    Returns
    -------
    ax (ny, nx+1), ay (ny+1, nx), irhod (ny, nx), mass (ny, nx) : ndarrays of float32
        as the :class:`FdtdGrid` attributes
    """
    ny, nx = d.shape
    d[:_PAD, :] = 0
    d[-_PAD:, :] = 0
    d[:, :_PAD] = 0
    d[:, -_PAD:] = 0
    mu = material.shear_modulus
    solid = d > 0
    mud = mu * d
    ax = np.zeros((ny, nx + 1))
    both = solid[:, 1:] & solid[:, :-1]
    ax[:, 1:-1] = np.where(both, 0.5 * (mud[:, 1:] + mud[:, :-1]), 0.0)
    ay = np.zeros((ny + 1, nx))
    both = solid[1:, :] & solid[:-1, :]
    ay[1:-1, :] = np.where(both, 0.5 * (mud[1:, :] + mud[:-1, :]), 0.0)
    irhod = np.where(solid, 1.0 / (material.density * np.where(solid, d, 1.0)), 0.0)
    mass = np.where(solid, mu * (mode_order * math.pi) ** 2 / np.where(solid, d, 1.0), 0.0)
    return tuple(np.asarray(a, dtype=np.float32) for a in (ax, ay, irhod, mass))


def build_grid(plate, material, mode_order, cell_size, cfl=0.9, bounds=None, rotation=None) -> FdtdGrid:
    """Rasterise a plate and choose a stable time step.

    Parameters
    ----------
    plate : gwmap.geometry.Plate
    material : gwmap.physics.Material
    mode_order : int  SH mode n
    cell_size : float  h [m]
    cfl : float  fraction of the stability bound used for dt
    bounds : (xmin, ymin, xmax, ymax) or None
        Region to grid [m], in the grid's frame; default the plate's bounding box there.
    rotation : float or None
        Grid frame angle [rad]; default :func:`grid_orientation` of the outline.
    """
    grid, rotation, plate = plate_lattice(plate, cell_size, bounds, rotation)
    ny, nx = grid.shape
    if nx * ny > MAX_GRID_CELLS:
        raise SimulationError(
            f"the grid would have {nx * ny:,} cells (cell {grid.resolution * 1e3:.3g} mm); use a smaller plate or simulation.cell_mm larger"
        )
    g = FdtdGrid(grid, *grid_coefficients(plate.rasterise(grid), material, mode_order), 0.0)
    lam = max_eigenvalue(g)
    dt = cfl * 2.0 / math.sqrt(lam)
    return FdtdGrid(g.grid, g.ax, g.ay, g.irhod, g.mass, dt, rotation)


def max_eigenvalue(g: FdtdGrid, iterations=60, seed=0) -> float:
    """Largest eigenvalue of -M^{-1} L by power iteration, with a 2% safety margin.

    The iteration converges from below, so the margin keeps dt stable.
    """
    rng = np.random.default_rng(seed)
    solid = g.irhod > 0
    # start from the checkerboard (the stencil's highest mode) plus noise
    jj, ii = np.indices(solid.shape)
    v = np.where(solid, (-1.0) ** (jj + ii) + 0.1 * rng.standard_normal(solid.shape), 0.0)
    # the operator is self-adjoint in the M-weighted inner product: iterate with it
    w = 1.0 / np.where(solid, g.irhod.astype(float), 1.0) * solid
    ax, ay, ir, ms = (a.astype(float) for a in (g.ax, g.ay, g.irhod, g.mass))
    inv24h = 1.0 / (24.0 * g.h)
    lists = boundary_corrections(ax, ay, ir, inv24h).arrays
    lam = 0.0
    for _ in range(iterations):
        out = apply_operator(v, ax, ay, ir, ms, lists, inv24h)
        num = -np.sum(w * v * out)
        den = np.sum(w * v * v)
        lam = num / den
        v = -out / math.sqrt(np.sum(w * out * out) / den)
    if not (lam > 0 and math.isfinite(lam)):
        raise SimulationError("the plate has no solid cells at this cell size; check plate.outline_mm or simulation.cell_mm")
    return 1.02 * lam


def line_weights(grid: GridSpec, ends, weights=None, density=4):
    """Bilinear cell weights of straight lines, sampled ``density`` points per cell.

    Parameters
    ----------
    grid : GridSpec
    ends : (m, 2, 2) ndarray of float  end points of m lines [m]
    weights : (m,) ndarray of float or None
        Line strength; None: each line's weights sum to 1 (a receiver average).
    density : int  sample points per cell length along the line

    Returns
    -------
    j, i : (k,) ndarray of int64  cell indices
    w : (k,) ndarray of float64
    line : (k,) ndarray of int64  which line each entry belongs to
    """
    h = grid.resolution
    js, is_, ws, ls = [], [], [], []
    for li, (a, b) in enumerate(np.asarray(ends, dtype=float)):
        length = float(np.hypot(*(b - a)))
        n = max(2, int(math.ceil(density * length / h)) + 1)
        s = (np.arange(n) + 0.5) / n
        pts = a + s[:, None] * (b - a)
        fx = (pts[:, 0] - grid.origin[0]) / h - 0.5
        fy = (pts[:, 1] - grid.origin[1]) / h - 0.5
        i0 = np.floor(fx).astype(np.int64)
        j0 = np.floor(fy).astype(np.int64)
        tx = fx - i0
        ty = fy - j0
        if weights is None:
            per = np.full(n, 1.0 / n)
        else:
            # line density w per unit length -> cell source density (divide by h^2)
            per = np.full(n, weights[li] * length / n / h**2)
        for dj, di, wb in ((0, 0, (1 - tx) * (1 - ty)), (0, 1, tx * (1 - ty)), (1, 0, (1 - tx) * ty), (1, 1, tx * ty)):
            js.append(j0 + dj)
            is_.append(i0 + di)
            ws.append(per * wb)
            ls.append(np.full(n, li))
    j = np.concatenate(js)
    i = np.concatenate(is_)
    w = np.concatenate(ws)
    line = np.concatenate(ls)
    # merge duplicates so the kernel touches each (line, cell) once
    key = (line * grid.shape[0] + j) * grid.shape[1] + i
    uk, inv = np.unique(key, return_inverse=True)
    wsum = np.bincount(inv, weights=w)
    line_u = uk // (grid.shape[0] * grid.shape[1])
    rem = uk % (grid.shape[0] * grid.shape[1])
    return rem // grid.shape[1], rem % grid.shape[1], wsum, line_u


def simulate_emat(g: FdtdGrid, emat, centre, angle, source, extra_receivers=None, tdc=None, threads=1):
    """Run one shot: the PPM EMAT at ``centre`` with wave axis ``angle``.

    Parameters
    ----------
    g : FdtdGrid
    emat : PPMEmat
    centre : (2,) [m]; angle : float [rad]
    source : (nt,) ndarray of float
        Source time function at t = n * g.dt (already time-dispersion warped
        when ``tdc`` is given).
    extra_receivers : (m, 2, 2) ndarray or None
        Further receiver lines (e.g. the calibration receiver).
    tdc : TimeDispersion or None
        Applied to the recorded traces.
    threads : int
        Threads of the time loop (row blocks; the result does not depend on it).

    Returns
    -------
    (2 + m, nt) ndarray of float64: receiver minus, plus, then extras; u at t = n dt.
    """
    nt = len(source)
    where = (float(centre[0]), float(centre[1]))
    centre = g.to_grid_frame(centre)
    angle = float(angle) - g.rotation
    ends, weights = emat.source_lines(centre, angle)
    # weights from the whole plate's lattice, then shifted into the window: the
    # same bits wherever a window falls
    lattice = g.grid if g.lattice is None else g.lattice
    j0, i0 = g.offset
    sj, si, sw, _ = line_weights(lattice, ends, weights)
    rec = emat.receiver_lines(centre, angle)
    if extra_receivers is not None:
        rec = np.concatenate([rec, g.to_grid_frame(np.asarray(extra_receivers, dtype=float))])
    rj, ri, rw, rc = line_weights(lattice, rec)
    sj, si, rj, ri = sj - j0, si - i0, rj - j0, ri - i0
    ny, nx = g.grid.shape
    for name, jj, ii in (("source", sj, si), ("receiver", rj, ri)):
        if jj.min() < 2 or ii.min() < 2 or jj.max() >= ny - 2 or ii.max() >= nx - 2 or np.any(g.irhod[jj, ii] == 0):
            raise SimulationError(f"the EMAT {name} at ({where[0] * 1e3:.1f}, {where[1] * 1e3:.1f}) mm is not fully on the plate")
    # work with O(1) fields: the tiny amplitudes of the physical units would
    # put the wavefront's tails into float32 denormals, which are ~100x slower
    peak = float(np.max(np.abs(sw * g.irhod[sj, si])) * g.dt**2 * np.max(np.abs(source)))
    amp = 1.0 / peak if peak > 0 else 1.0
    sw = sw * amp
    u0 = np.zeros((ny, nx), np.float32)
    u1 = np.zeros((ny, nx), np.float32)
    out = np.zeros((len(rec), nt))
    inv24h = 1.0 / (24.0 * g.h)
    lists = g.kernel_lists
    bad = run_leapfrog(
        u0, u1, g.ax, g.ay, g.irhod, g.mass, lists,
        sj.astype(np.int64), si.astype(np.int64), sw.astype(np.float32), np.asarray(source, np.float32),
        rj.astype(np.int64), ri.astype(np.int64), rw.astype(np.float64), rc.astype(np.int64),
        out, np.float32(g.dt**2), np.float32(inv24h), threads=threads,
    )  # fmt: skip
    if bad >= 0:
        raise SimulationError(f"the full-wave simulation became unstable at step {bad}; lower simulation.cfl")
    out /= amp
    if tdc is not None:
        out = tdc.unwarp_trace(out)
    if not np.all(np.isfinite(out)):
        raise SimulationError("the full-wave simulation produced non-finite values; lower simulation.cfl")
    return out
