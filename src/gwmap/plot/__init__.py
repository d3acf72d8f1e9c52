"""Matplotlib figures of the guided-wave mapping chain.

Every plotting function takes a matplotlib ``Axes`` first, draws on it and
returns a ``dict`` of the artists it made (keys documented per function).
pyplot is never used: figures are plain :class:`matplotlib.figure.Figure`
objects from :func:`new_figure`, written by :func:`save_figure`, so importing
this package changes neither the backend nor any global matplotlib state.
The core of gwmap never imports this package; only the report and CLI layers
above it do, so mapping without figures needs no matplotlib.

Arguments are SI (m, s, Hz, rad); axes are labelled in engineer's units (mm,
us, kHz, deg, m/s). Apart from :mod:`gwmap.physics` (dispersion curves) every
function takes plain NumPy arrays. The figures follow the reference work:
Figs. 4/10 scenario and path, 6 dispersion, 7/9 directivity, 8 echo
envelopes, 11 occupancy map.

One module per figure family, all re-exported here (import from
``gwmap.plot``, not from the submodules):

``_common``
    :func:`new_figure`, :func:`save_figure` and the shared argument checks.
``scenario``
    :func:`plot_scenario`.
``physics``
    :func:`plot_dispersion`, :func:`plot_directivity`.
``signals``
    :func:`plot_ascan`, :func:`plot_echo_envelopes`.
``maps``
    :func:`plot_range_fit`, :func:`plot_map`.
"""

from ._common import new_figure, save_figure
from .maps import REFERENCE_NMSE as REFERENCE_NMSE  # public before the split, never in __all__
from .maps import plot_map, plot_range_fit
from .physics import plot_directivity, plot_dispersion
from .scenario import plot_scenario
from .signals import plot_ascan, plot_echo_envelopes

__all__ = [
    "new_figure",
    "save_figure",
    "plot_dispersion",
    "plot_directivity",
    "plot_scenario",
    "plot_ascan",
    "plot_echo_envelopes",
    "plot_range_fit",
    "plot_map",
]
