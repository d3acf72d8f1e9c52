"""The full-wave forward model (``simulation.model: fdtd``).

Per scenario, once: the plate grid (or, on a plate larger than a frame's
window, the plate's lattice and thickness classes, cut per frame into a window
around its EMAT: :mod:`.window`); a stable time step shared with a reference
plate; the direct-wave reference of every distinct EMAT orientation
(the same EMAT centred on a plate so large that nothing reflects inside the
reference window: what ranging subtracts instead of gating the direct wave);
and the chain's fixed delay, from a calibration receiver line on the axis of the
reference run, ``CALIBRATION_DISTANCE`` from the EMAT centre: the delay at which
the dispersion-compensated envelope (the default ranger's) puts that pulse at
its distance, and, for the envelope ranger, the correlation-envelope peak time
minus the distance over the exact group velocity (:mod:`.calibration`).
"""

from dataclasses import replace
import math

import numpy as np

from ..errors import SimulationError
from ..geometry import Plate
from ..physics.stencil import SCHEME_CELL_KEY
from .base import ForwardModel, unique_angles
from .calibration import CALIBRATION_DISTANCE, dispersion_delay, envelope_delay, scenario_fix, with_envelope_delay
from .fdtd import MAX_GRID_CELLS, build_grid, default_cell_size, plate_lattice, simulate_emat
from .time_dispersion import TimeDispersion
from .window import plate_windows, scheme_max_group_velocity, window_half_cells, window_time_step

__all__ = ["FdtdModel", "CALIBRATION_DISTANCE"]


def _taper(n, start):
    """1 up to ``start``, a half-cosine down to 0 at n."""
    w = np.ones(n)
    m = n - start
    if m > 0:
        w[start:] = 0.5 * (1 + np.cos(np.pi * np.arange(m) / m))
    return w


class FdtdModel(ForwardModel):
    """Full-wave SH_n simulation (see :mod:`gwmap.simulate.fdtd`).

    Each frame runs on the whole plate's grid, or, where a frame's window
    (:mod:`gwmap.simulate.window`: everything the receivers can hear inside the
    simulated time) is smaller than the plate, on that window cut out of the
    plate's lattice: the cost per frame then does not grow with the plate.

    Parameters
    ----------
    scenario : Scenario
    threads : int  threads of the set-up shots
    window : bool or None  True: always windows, False: always the whole plate,
        None (default): windows only where they are smaller than the plate
    """

    name = "fdtd"
    threaded_frames = True

    def __init__(self, scenario, *, threads=1, window=None):
        self.window_mode = window
        super().__init__(scenario, threads=threads)

    def _setup(self):
        sc = self.scenario
        tr = sc.transducer
        sim = sc.simulation
        h = sim.cell_size or default_cell_size(tr.mode, tr.frequency, sc.plate.thickness, sc.material.shear_velocity)
        lattice, rotation, plate = plate_lattice(sc.plate, h)
        self.lattice, self.cell = lattice, h
        t_ref, ref_grid = self._reference_grid(h, rotation)
        half = self._window_half(lattice, plate, ref_grid.dt)
        windowed = self.window_mode if self.window_mode is not None else 2 * half + 1 < max(lattice.shape)
        if windowed:
            self.grid = None
            self.windows = plate_windows(plate, lattice, rotation, sc.material, tr.mode.order, half)
            dt = min(ref_grid.dt, window_time_step(self.windows, plate, sim.cfl))
        else:
            self.windows = None
            grid = build_grid(sc.plate, sc.material, tr.mode.order, h, cfl=sim.cfl)
            dt = min(grid.dt, ref_grid.dt)
            self.grid = replace(grid, dt=dt)
        self.ref_grid = replace(ref_grid, dt=dt)
        self.dt = dt
        self.n_samples = int(math.ceil(self.duration / dt)) + 1
        self._reference_shots(t_ref)

    def _reference_grid(self, h, rotation):
        """Reference window t_ref [s] and the reference plate's grid: the direct wave plus
        its dispersive tail, and the calibration pulse; the reference plate is large
        enough that no edge echo reaches any receiver inside it."""
        sc = self.scenario
        emat = sc.transducer.emat
        cT = sc.material.shear_velocity
        near = (emat.receiver_offset + emat.length / 2) / self.group_velocity + self.burst.duration
        t_ref = max(3.0 * near, CALIBRATION_DISTANCE / self.group_velocity + 2.5 * self.burst.duration)
        t_ref = min(t_ref, self.duration)
        half = 0.5 * (cT * t_ref + emat.length / 2 + max(emat.receiver_offset, CALIBRATION_DISTANCE)) + 3 * h
        square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        # in the plate grid's frame, so each reference shot is discretised like the
        # frames it serves (same EMAT angle to the cells)
        ref_plate = Plate(square, sc.plate.thickness).transformed(rotation, (0.0, 0.0))
        sim = sc.simulation
        return t_ref, build_grid(ref_plate, sc.material, sc.transducer.mode.order, h, cfl=sim.cfl, rotation=rotation)

    def _window_half(self, lattice, plate, dt_max):
        """Window half-width [cells] for this scenario's frames (:mod:`.window`).

        The time step is at most ``dt_max``, so the raw run lasts at most
        duration + 2 bursts + 2 dt_max, and the scheme's fastest group velocity at
        ``dt_max`` bounds the one at the final dt (it grows with dt).
        """
        sc = self.scenario
        levels = [plate.thickness] + [w.thickness for w in plate.thickness_regions]
        c_max = scheme_max_group_velocity(sc.material.shear_velocity, levels, sc.transducer.mode.order,
                                          lattice.resolution, dt_max)  # fmt: skip
        t_sim = self.duration + 2 * self.burst.duration + 2 * dt_max
        half = window_half_cells(lattice.resolution, c_max, t_sim, sc.transducer.emat.footprint_radius)
        if 2 * half + 1 < max(lattice.shape) and (2 * half + 1) ** 2 > MAX_GRID_CELLS:
            raise SimulationError(f"simulation.duration_us={self.duration * 1e6:.0f} needs a window of {(2 * half + 1) ** 2:,} "
                                  f"cells per frame; shorten it or make simulation.cell_mm larger")  # fmt: skip
        return half

    def _reference_shots(self, t_ref):
        """Time-dispersion transforms, the source, the direct-wave references and the chain delay."""
        sc = self.scenario
        tr = sc.transducer
        emat = tr.emat
        dt = self.dt
        sim = sc.simulation
        # simulate a little longer than kept, so the time-dispersion transform
        # sees no truncation edge inside the kept window
        nt = self.n_samples + int(math.ceil(2 * self.burst.duration / dt))
        nt_ref = int(math.ceil(1.15 * t_ref / dt))
        f_max = tr.frequency * (1 + 4.0 / tr.cycles)
        tdc = TimeDispersion(nt, dt, f_max) if sim.time_dispersion_correction else None
        tdc_ref = TimeDispersion(nt_ref, dt, f_max) if sim.time_dispersion_correction else None
        self._tdc = tdc
        t = np.arange(nt) * dt
        src = self.burst(t)
        self._source = tdc.warp_source(src) if tdc else src
        src_ref = self._source[:nt_ref] if tdc is None else tdc_ref.warp_source(src[:nt_ref])

        angles, self._ref_index = unique_angles(self.plan.angles)
        cal_line = cal = None
        refs = np.zeros((len(angles), 2, self.n_samples))
        taper = _taper(nt_ref, int(t_ref / dt))
        for r, a in enumerate(angles):
            extra = None
            if r == 0:
                ax = np.array([math.cos(a), math.sin(a)])
                nr = np.array([-ax[1], ax[0]])
                m = CALIBRATION_DISTANCE * ax
                cal_line = np.array([[m - 0.5 * emat.aperture * nr, m + 0.5 * emat.aperture * nr]])
                extra = cal_line
            out = simulate_emat(self.ref_grid, emat, (0.0, 0.0), float(a), src_ref, extra, tdc_ref, threads=self.setup_threads)
            n_keep = min(nt_ref, self.n_samples)
            refs[r, :, :n_keep] = (out[:2] * taper)[:, :n_keep]
            if r == 0:
                cal = out[2]
        # the chain delay, with each ranging estimator (calibration.py); the
        # dispersion ranger's sees the calibration pulse tapered like the references
        # (nothing from the reference plate's edges reaches the line before t_ref)
        exc = self.burst.samples(dt)[1]
        self.calibration_delay_envelope = envelope_delay(cal, exc, dt, CALIBRATION_DISTANCE, self.group_velocity,
                                                         int(t_ref / dt))
        self.calibration_delay = dispersion_delay(cal * taper, exc, dt, CALIBRATION_DISTANCE, self.group_velocity,
                                                  sc.plate.thickness, sc.material.shear_velocity, tr.mode.order,
                                                  self.n_samples, source_lines=tr.emat.axial_lines(), cell=self.cell,
                                                  fix=scenario_fix(self.group_velocity, self.burst.duration))  # fmt: skip
        # amplitudes relative to the direct wave's peak at the receivers
        self.scale = 1.0 / float(np.max(np.abs(refs[0])))
        self.references = refs * self.scale

    def frame_grid(self, k):
        """The grid frame k runs on: the whole plate's, or its window (:mod:`.window`)."""
        if self.windows is None:
            return self.grid
        return self.windows.at(self.plan.positions[k], self.dt)

    def header(self):
        """Scan-file header; its metadata also holds the envelope ranger's chain delay and
        the solver's cell (``fdtd_cell_m``: the dispersion ranger undoes the scheme's own
        dispersion, :mod:`gwmap.physics.stencil`)."""
        h = with_envelope_delay(super().header(), self.calibration_delay_envelope)
        return replace(h, metadata={**h.metadata, SCHEME_CELL_KEY: float(self.cell)})

    def _simulate(self, k):
        out = simulate_emat(
            self.frame_grid(k),
            self.scenario.transducer.emat,
            self.plan.positions[k],
            float(self.plan.angles[k]),
            self._source,
            None,
            self._tdc,
        )
        return out[:, : self.n_samples] * self.scale
