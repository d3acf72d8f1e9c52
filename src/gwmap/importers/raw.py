"""What every measured-data reader returns: frames as recorded, before poses and checks.

A reader (NPZ, MAT, CSV folder, MFMC) turns a file into :class:`RawFrames` and
does nothing else: it checks the file's structure (names, shapes, types) and
raises :class:`gwmap.errors.ImportDataError` naming the field, but it keeps bad
*values* (NaN samples, clipped frames, duplicate times) so that the data checks
(:mod:`gwmap.scans.checks`) can count and skip them frame by frame. All values
SI (s, rad, m).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

__all__ = ["RawFrames"]


@dataclass(frozen=True, eq=False)
class RawFrames:
    """Frames as a reader found them.

    Parameters
    ----------
    ascans : (n, 2, m) ndarray of float64 or float32
        A-scan pairs, channel 0 the receiver at -s, channel 1 at +s; may hold
        non-finite values (counted and skipped later). Readers keep float32 data
        float32 (exact, half the memory); anything else is float64.
    dt : float
        Sample interval [s].
    t0 : float
        Time of sample 0 after the start of the excitation [s].
    time : (n,) ndarray of float64 or None
        Each frame's time on the pose log's clock [s]; None when the source
        gives the probe placement itself (MFMC).
    direction : (n,) ndarray of float64 or None
        EMAT wave axis relative to the robot heading [rad]; with ``probe_position``
        None unless the source also records the robot heading (gwmap-written MFMC).
    excitation : (k,) ndarray of float64 or None
        Drive signal sampled at ``dt`` from t = 0; None: the probe file's Hann burst.
    references : (r, 2, m) ndarray of float64 or None
        Direct-wave reference pairs on a clear plate.
    reference_direction : (r,) ndarray of float64 or None
        Wave-axis direction relative to the robot heading of each reference [rad].
    probe_position : (n, 2) ndarray of float64 or None
        EMAT centre in the plate frame [m], when the source records it (MFMC).
    probe_angle : (n,) ndarray of float64 or None
        Wave-axis direction in the plate frame [rad], with ``probe_position``.
    source : str
        What was read, for messages and metadata (e.g. ``"npz:scan.npz"``).
    metadata : dict
        Extra scalar provenance to keep in the scan file's ``/metadata``.
    pose : (n, 3) ndarray of float64 or None
        Robot pose (x, y [m], heading [rad]) as the source records it (gwmap-written
        MFMC): kept where it still agrees with ``probe_position`` / ``probe_angle`` and
        the mount, so the heading comes back on its own branch (+pi stays +pi).
    frame_index : (n,) ndarray of int64 or None
        Each frame's number as the source records it (gwmap-written MFMC: its row in
        the first source); None: its row in this file.
    group_velocity : float or None
        The group velocity [m/s] the source's scan file held (gwmap-written MFMC).
    gwmap_metadata : dict or None
        The scan file's own ``/metadata`` (gwmap-written MFMC), also merged into
        ``metadata``: its calibration and import provenance win over the probe file's.
    """

    ascans: np.ndarray
    dt: float
    t0: float
    time: Optional[np.ndarray] = None
    direction: Optional[np.ndarray] = None
    excitation: Optional[np.ndarray] = None
    references: Optional[np.ndarray] = None
    reference_direction: Optional[np.ndarray] = None
    probe_position: Optional[np.ndarray] = None
    probe_angle: Optional[np.ndarray] = None
    source: str = ""
    metadata: dict = field(default_factory=dict)
    pose: Optional[np.ndarray] = None
    frame_index: Optional[np.ndarray] = None
    group_velocity: Optional[float] = None
    gwmap_metadata: Optional[dict] = None

    @property
    def n_frames(self) -> int:
        """Number of frames n."""
        return len(self.ascans)
