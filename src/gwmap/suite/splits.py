"""The suite's two disjoint seed ranges: *tune* and *test* (DESIGN.md section 4).

Any constant of gwmap that is not derived from physics may be chosen on the
tune split only; the README reports the test split. The two ranges never
overlap, so a figure on the test split is a measure on plates no constant saw.
"""

from __future__ import annotations

from ..errors import GwmapError

__all__ = ["TUNE_SEEDS", "TEST_SEEDS", "SPLITS", "split_seeds"]

#: seeds any constant may be chosen on
TUNE_SEEDS = range(1000, 2000)
#: seeds the README reports; never used to choose anything
TEST_SEEDS = range(2000, 3000)
SPLITS = {"tune": TUNE_SEEDS, "test": TEST_SEEDS}


def split_seeds(split, n=None) -> list:
    """The first ``n`` seeds of a split.

    Parameters
    ----------
    split : str  ``"tune"`` or ``"test"``
    n : int or None  how many (None: the whole split, 1000 seeds)

    Returns
    -------
    list of int
    """
    if split not in SPLITS:
        raise GwmapError(f"split={split!r} is not one of {sorted(SPLITS)}")
    seeds = SPLITS[split]
    if n is None:
        return list(seeds)
    if not 0 <= int(n) <= len(seeds):
        raise GwmapError(f"n={n} must be between 0 and {len(seeds)} (the seeds of the {split} split)")
    return list(seeds[: int(n)])
