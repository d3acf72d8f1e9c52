"""A generated benchmark suite: plates drawn from seeds, mapped end to end.

Each seed gives one plate (:func:`generate_plate`: rectangles at any rotation,
L, T and U outlines, trapezoids, irregular convex and concave polygons, with
0-3 rectangular, circular, slot or triangular holes, 300-800 mm) and one path
(:func:`generate_path`: a loop or a lawnmower, kept far enough from every edge
and hole that the EMAT fits at every pose and direction). :func:`suite_scenario`
writes them as scenario YAML with the README's transducer and the users'
``overrides`` (dotted scenario keys, the design-study tool); :func:`run_suite`
runs seeds x steps x direction sets through :func:`gwmap.pipeline.run` and
returns one row of metrics per case; :func:`summarize` gives medians and 10th
percentiles of the edge measures.

Splits (DESIGN.md section 4, "Honest generalisation"): seeds 1000-1999 are the
*tune* split (:data:`TUNE_SEEDS`), seeds 2000-2999 the *test* split
(:data:`TEST_SEEDS`); :func:`split_seeds` gives the first n of either. A
constant that is not derived from physics may be chosen on the tune split
only, and the README reports the test split; the two never share a seed.

``benchmarks/map_suite.py`` is the command line. Nothing in gwmap imports this
package except the CLI (it sits after :mod:`gwmap.pipeline`).
"""

from .generate import DEFAULT_TRANSDUCER, SuiteCase, apply_overrides, case_clearance_mm, emat_clearance_mm, suite_case, suite_scenario
from .figure import plot_metric_by, save_suite_figure, suite_figure
from .paths import PATH_KINDS, generate_path
from .plates import HOLE_KINDS, OUTLINE_KINDS, generate_plate, plate_polygon
from .runner import DIRECTIONS_3, DIRECTIONS_12, SUMMARY_METRICS, directions_for, run_case, run_suite, suite_cases, summarize, write_suite
from .splits import SPLITS, TEST_SEEDS, TUNE_SEEDS, split_seeds

__all__ = [
    "DEFAULT_TRANSDUCER",
    "DIRECTIONS_3",
    "DIRECTIONS_12",
    "HOLE_KINDS",
    "OUTLINE_KINDS",
    "PATH_KINDS",
    "SPLITS",
    "SUMMARY_METRICS",
    "TEST_SEEDS",
    "TUNE_SEEDS",
    "SuiteCase",
    "apply_overrides",
    "case_clearance_mm",
    "directions_for",
    "emat_clearance_mm",
    "generate_path",
    "generate_plate",
    "plate_polygon",
    "plot_metric_by",
    "run_case",
    "run_suite",
    "save_suite_figure",
    "split_seeds",
    "suite_case",
    "suite_cases",
    "suite_figure",
    "suite_scenario",
    "summarize",
    "write_suite",
]
