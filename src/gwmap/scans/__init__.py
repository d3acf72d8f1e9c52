"""The scan store: A-scan pairs, poses and probe set-up in one HDF5 file.

Simulated and measured data enter the rest of gwmap only through this file, so a
measured crawler data set is converted to the layout below and nothing else changes.
The layout follows the spirit of MFMC (root ``TYPE``/``VERSION``, SI units, one
probe position and direction per frame, samples appendable along frames).

Data layout (format VERSION 1.0, all values SI: m, s, Hz, rad)
-------------------------------------------------------------
``/`` (root) attributes
    ``TYPE = "gwmap-scans"``, ``VERSION = "1.0"``, ``units = "SI"`` (optional, but
    when present it must be ``"SI"``), ``scenario_yaml`` (optional, str: the scenario
    text), ``n_frames_committed`` (optional int: frames 0..n-1 are complete; when
    absent every stored frame counts).
``/metadata`` group (optional)
    One scalar attribute (str, int, float or bool) per key, e.g. ``source =
    "measured"``, ``model``, ``mode = "SH1"``, ``scenario_hash``, ``gwmap_version``.
``/probe`` group attributes
    ``receiver_offset`` [m] distance s of each receiver from the EMAT centre along
    the wave axis; ``frequency`` [Hz] centre frequency; ``group_velocity`` [m/s] of
    the mode used for ranging.
``/sequence`` group
    ``samples`` (n_frames, 2, n_samples) float32 A-scans (amplitude in any consistent
    unit), attributes ``dt`` [s] sample interval, ``t0`` [s] time of sample 0 after
    the start of the excitation, ``channel_names = ["minus", "plus"]``: channel 0 is
    the receiver at -s along the wave axis, channel 1 the one at +s.
    ``excitation`` (n_exc,) float64 drive signal sampled at ``dt`` from t = 0.
    ``pose`` (n_frames, 3) float64 robot pose x [m], y [m], heading [rad].
    ``probe_position`` (n_frames, 2) float64 EMAT centre x, y [m] in the plate frame.
    ``probe_angle`` (n_frames,) float64 wave-axis direction [rad], counter-clockwise
    from +x (the +s receiver looks along it).
    ``frame_index`` (n_frames,) int64 index of the frame in the acquisition plan.
    ``reference_index`` (n_frames,) int32 row of ``/references`` for the frame, -1
    for none.
``/references`` (n_refs, 2, n_samples) float32 (optional)
    Direct-wave reference pairs (same EMAT, no reflector in the window) that ranging
    subtracts; same channel order, ``dt`` and ``t0`` as ``samples``.

MATLAB writes arrays column-major: an array of size [n_samples, 2, n_frames] in
MATLAB appears here as (n_frames, 2, n_samples).  Writers append frame by frame and
raise ``n_frames_committed`` last, so after a crash the datasets may be longer than
``n_frames_committed``; readers trim to it.

The package splits by job: :mod:`gwmap.scans.layout` holds the validated values
(:class:`ScanHeader`, :class:`ScanSet`), :mod:`gwmap.scans.store` the HDF5 reading
and writing (:func:`read_scans`, :func:`write_scans`, :class:`ScanWriter`).
"""

from .layout import CHANNEL_NAMES, FILE_TYPE, FORMAT_VERSION, ScanHeader, ScanSet
from .store import ScanWriter, read_header, read_scans, write_scans
from .store import update_metadata
from .store import EXCITATIONS_GROUP, add_excitation, excitation_names

__all__ = ["ScanHeader", "ScanSet", "ScanWriter", "read_scans", "read_header", "write_scans", "update_metadata",
           "add_excitation", "excitation_names", "EXCITATIONS_GROUP",
           "FILE_TYPE", "FORMAT_VERSION", "CHANNEL_NAMES"]
