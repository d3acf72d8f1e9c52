"""Hypothesis profiles: CI runs are reproducible (a fixed example sequence, so a
submission is judged on the same inputs every time); GWMAP_HYPOTHESIS=explore draws
fresh random examples (with GWMAP_FUZZ_EXAMPLES raised for a nightly fuzz)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile("explore" if os.environ.get("GWMAP_HYPOTHESIS") == "explore" else "ci")
