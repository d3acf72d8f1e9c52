"""Per-frame grid windows of the full-wave model: each frame on the plate near its EMAT.

Why a window is exact
---------------------
The scheme is explicit, and energy in it travels no faster than its fastest
group velocity c_max (:func:`scheme_max_group_velocity`). A receiver's trace up
to the simulated time T can only feel a plate cell q if a signal can go from a
source cell to q and back to a receiver cell in that time, |q - p_s| + |q - p_r|
<= c_max T. With every source and receiver cell within r_e of the EMAT centre c,
that needs |q - c| <= c_max T / 2 + r_e. A window holding that disc, with void
(zero flux) outside, therefore gives the whole plate's traces: the waves that
meet the window's cut come back after T. :func:`window_half_cells` adds the cells
where the cut changes the stencil (one step reaches 3 cells) and the bilinear
spread of the source and receiver lines (2 cells) to that radius.

c_max is the leapfrog scheme's, not the equation's c_T: the discrete dispersion
relation of the 4th-order staggered stencil with leapfrog in time,
sin(w dt / 2) = (dt / 2) sqrt(c_T^2 (K(kx)^2 + K(ky)^2) + c_T^2 (n pi / d)^2),
K(k) = (27 sin(k h / 2) - sin(3 k h / 2)) / (12 h), has a group velocity
|grad w| up to 1.08 c_T (SH1) and 1.10 c_T (SH0) at 0.9 of the stability limit
and the default cell (short diagonal waves: the spatial stencil alone stays
below c_T, the leapfrog step speeds them up by 1 / cos(w dt / 2)). The time
window T is the raw leapfrog run's, including the tail that
:class:`~gwmap.simulate.time_dispersion.TimeDispersion` needs.

Measured (tests/test_fdtd_window.py): windows agree with the whole plate to
~1e-8 of the trace's peak and with each other to ~1e-9 (the vector loops start
elsewhere), far below float32's 1.2e-7. For SH0, whose every frequency travels
at c_T, a window sized with c_T instead of c_max is off by ~3e-8 of the peak
(the scheme's fast short waves), one sized with 0.9 c_T by ~2e-2 in its late
samples. For SH1 the energy travels at c_g(f) < c_T (c_T / c_g = 1.41 at
227 kHz), so there only the fast short waves, near round-off, need the full radius.

Anchoring
---------
A window is a block of the whole plate's lattice (:func:`~gwmap.simulate.fdtd.plate_lattice`,
in the plate's own frame): its cells, their thickness classes (rasterised once
per model, one byte per cell), their coefficients and the source and receiver
weights (computed on the lattice, then shifted) are those of the whole-plate
grid, so the traces agree with the whole plate to float32 round-off wherever a
window falls.
"""

from dataclasses import dataclass
import math

import numpy as np

from ..errors import SimulationError
from ..geometry import GridSpec
from .fdtd import PAD_CELLS as _PAD
from .fdtd import FdtdGrid, grid_coefficients, max_eigenvalue

__all__ = ["PlateWindows", "plate_windows", "scheme_max_group_velocity", "window_half_cells", "interior_eigenvalue",
           "MAX_CLASS_CELLS", "WINDOW_MARGIN_CELLS"]

#: cells between the radius and the window's edge: the void border (``_PAD``), the
#: 3 cells next to it whose stencil the cut changes, and the 2-cell bilinear
#: spread of the source and receiver lines about their points
WINDOW_MARGIN_CELLS = _PAD + 3 + 2

#: cells of the whole plate's class map (one byte each): about a 30 m square plate
#: at the default cell of 1.53 mm
MAX_CLASS_CELLS = 400_000_000

#: cells around a wall-loss region in the box whose operator sets the time step
_BOX_MARGIN = 8

_STRIP_CELLS = 1 << 18  # cells rasterised at once: ~60 bytes of temporaries each


def interior_eigenvalue(shear_velocity, thickness, mode_order, h) -> float:
    """Largest eigenvalue [1/s^2] of -M^-1 L for a plate of constant thickness.

    The checkerboard's, c_T^2 (2 (7 / (3 h))^2 + (n pi / d)^2). It bounds every
    constant-thickness plate, holes and edges included: the mirror at a free face
    only moves a stencil weight onto a neighbour of the opposite sign, so no row or
    column of D grows past its interior sum 56 / (24 h), and by Gershgorin on the
    symmetric form no eigenvalue exceeds the interior bound.
    """
    return shear_velocity**2 * (2.0 * (7.0 / (3.0 * h)) ** 2 + (mode_order * math.pi / thickness) ** 2)


def scheme_max_group_velocity(shear_velocity, thicknesses, mode_order, h, dt, n=401) -> float:
    """Fastest group velocity [m/s] of the discrete scheme over all wavenumbers and directions.

    Evaluated on an n x n grid of k h / 2 in [0, pi/2]^2 (the Brillouin zone by
    symmetry) from the discrete dispersion relation in the module docstring; the
    grid's maximum is raised by 0.5 % for what falls between its points.

    Parameters
    ----------
    shear_velocity : float  c_T [m/s]
    thicknesses : sequence of float  the plate's thickness levels [m] (the cutoff term)
    mode_order : int  SH mode n
    h : float  cell [m]; dt : float  time step [s]
    """
    th = np.linspace(0.0, math.pi / 2, n)
    big_k = (27.0 * np.sin(th) - np.sin(3.0 * th)) / (12.0 * h)  # K(k), k h / 2 = th
    slope = (27.0 * np.cos(th) - 3.0 * np.cos(3.0 * th)) / 24.0  # dK / dk
    kx, ky = np.meshgrid(big_k, big_k)
    sx, sy = np.meshgrid(slope, slope)
    c2 = shear_velocity**2
    best = 0.0
    for d in thicknesses:
        omega = np.sqrt(c2 * (kx**2 + ky**2) + c2 * (mode_order * math.pi / d) ** 2)
        cos_half = np.sqrt(np.clip(1.0 - (0.5 * omega * dt) ** 2, 1e-12, None))
        v = c2 * np.hypot(kx * sx, ky * sy) / np.where(omega > 0, omega, 1.0) / cos_half
        best = max(best, float(np.max(v)))
    return 1.005 * best


def window_half_cells(h, speed, time, extent) -> int:
    """Half-width [cells] of the window about the EMAT's centre cell.

    Parameters
    ----------
    h : float  cell [m]
    speed : float  c_max [m/s]
    time : float  simulated time T [s] (the raw run, tail included)
    extent : float  r_e, farthest source or receiver point from the EMAT centre [m]
    """
    return int(math.ceil((0.5 * speed * time + extent) / h)) + 1 + WINDOW_MARGIN_CELLS


@dataclass(frozen=True)
class PlateWindows:
    """The whole plate's lattice and thickness classes, cut into a grid per frame.

    Attributes
    ----------
    lattice : GridSpec  the whole plate's padded grid, in the grid's frame
    rotation : float  grid frame angle [rad] (as :attr:`FdtdGrid.rotation`)
    classes : (ny, nx) ndarray of uint8 or uint16  0 void, k + 1 thickness ``levels[k]``
    levels : (m,) ndarray of float64  thickness levels [m]
    material : gwmap.physics.Material
    mode_order : int
    half : int  window half-width [cells] about the EMAT's centre cell
    """

    lattice: GridSpec
    rotation: float
    classes: np.ndarray
    levels: np.ndarray
    material: object
    mode_order: int
    half: int

    @property
    def covers_plate(self) -> bool:
        """Whether an unclipped window is at least the whole lattice on both axes."""
        ny, nx = self.lattice.shape
        return 2 * self.half + 1 >= max(ny, nx)

    def cut(self, rows, cols, dt) -> FdtdGrid:
        """The grid of lattice cells ``rows[0] <= j < rows[1]``, ``cols[0] <= i < cols[1]``.

        The outer ``_PAD`` cells of the block are void (the cut); dt [s] is the
        shared time step.
        """
        (j0, j1), (i0, i1) = rows, cols
        table = np.concatenate([[0.0], self.levels])
        d = table[self.classes[j0:j1, i0:i1]]
        h = self.lattice.resolution
        x0, y0 = self.lattice.origin
        spec = GridSpec((x0 + i0 * h, y0 + j0 * h), h, (j1 - j0, i1 - i0))
        coeff = grid_coefficients(d, self.material, self.mode_order)
        return FdtdGrid(spec, *coeff, float(dt), self.rotation, self.lattice, (int(j0), int(i0)))

    def at(self, centre, dt, half=None, shift=(0, 0)) -> FdtdGrid:
        """The window of a frame whose EMAT is centred at ``centre`` [m] (world frame).

        Parameters
        ----------
        centre : (2,) array_like of float [m]
        dt : float  time step [s]
        half : int or None  half-width [cells]; default :attr:`half`
        shift : (int, int)  (rows, columns) to move the window by (tests of anchoring)
        """
        half = self.half if half is None else int(half)
        c = np.asarray(centre, dtype=float)
        if self.rotation != 0.0:
            cr, sr = math.cos(self.rotation), math.sin(self.rotation)
            c = np.array([cr * c[0] + sr * c[1], -sr * c[0] + cr * c[1]])
        jc, ic = (int(v) for v in self.lattice.index_of(c))
        ny, nx = self.lattice.shape
        jc, ic = jc + int(shift[0]), ic + int(shift[1])
        rows = (max(0, jc - half), min(ny, jc + half + 1))
        cols = (max(0, ic - half), min(nx, ic + half + 1))
        return self.cut(rows, cols, dt)


def plate_classes(plate, lattice):
    """Thickness classes of a plate (in the grid's frame) on its lattice, a strip of rows at a time.

    The cell centres are the lattice's own (``origin + (index + 0.5) h``, the very
    floats of ``GridSpec.cell_centres``), so the classes give back
    ``plate.rasterise(lattice)`` bit for bit.

    Returns
    -------
    classes : (ny, nx) ndarray of uint8 or uint16; levels : (m,) ndarray of float64 [m]
    """
    ny, nx = lattice.shape
    if ny * nx > MAX_CLASS_CELLS:
        raise SimulationError(f"the plate's grid would have {ny * nx:,} cells (cell {lattice.resolution * 1e3:.3g} mm); "
                              f"use a smaller plate or simulation.cell_mm larger")  # fmt: skip
    levels = np.unique([plate.thickness] + [w.thickness for w in plate.thickness_regions])
    classes = np.zeros((ny, nx), np.uint8 if len(levels) < 255 else np.uint16)
    xs = lattice.x_centres()
    ys = lattice.y_centres()
    step = max(1, _STRIP_CELLS // nx)
    for j in range(0, ny, step):
        xx, yy = np.meshgrid(xs, ys[j : j + step])
        d = plate.thickness_at(np.stack([xx, yy], axis=-1))
        classes[j : j + step] = np.where(d > 0, np.searchsorted(levels, d) + 1, 0)
    return classes, levels


def plate_windows(plate, lattice, rotation, material, mode_order, half) -> PlateWindows:
    """:class:`PlateWindows` of a plate already in its grid's frame (see ``plate_lattice``)."""
    classes, levels = plate_classes(plate, lattice)
    return PlateWindows(lattice, float(rotation), classes, levels, material, int(mode_order), int(half))


def window_time_step(windows: PlateWindows, plate, cfl) -> float:
    """A stable time step [s] for every window of a plate (in its grid's frame), without its whole grid.

    The interior bound of each thickness level (:func:`interior_eigenvalue`, exact
    for constant thickness) and, where the thickness steps, the power-iteration
    estimate of :func:`~gwmap.simulate.fdtd.max_eigenvalue` (2 % margin) on a box
    around each wall-loss or attachment region: away from the steps every row of the operator is
    a constant-thickness row. A window's cut only lowers its rows (the mirror).
    """
    h = windows.lattice.resolution
    cT = windows.material.shear_velocity
    lam = max(interior_eigenvalue(cT, d, windows.mode_order, h) for d in windows.levels)
    ny, nx = windows.lattice.shape
    x0, y0 = windows.lattice.origin
    for region in plate.thickness_regions:
        p = np.asarray(region.polygon, dtype=float)
        lo = np.floor((p.min(axis=0) - (x0, y0)) / h).astype(int) - _BOX_MARGIN
        hi = np.ceil((p.max(axis=0) - (x0, y0)) / h).astype(int) + _BOX_MARGIN
        rows = (max(0, lo[1]), min(ny, hi[1]))
        cols = (max(0, lo[0]), min(nx, hi[0]))
        if rows[1] - rows[0] > 2 * _PAD and cols[1] - cols[0] > 2 * _PAD:
            box = windows.cut(rows, cols, 0.0)
            if np.any(box.irhod > 0):
                lam = max(lam, max_eigenvalue(box))
    return cfl * 2.0 / math.sqrt(lam)
