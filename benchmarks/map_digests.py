"""Digests of the built-in scenarios' ray-model maps and metrics (bit-identity check).

Simulates every built-in scenario with the ray model (a few seconds each), maps it
with the scenario's own mapping settings and prints, per scenario, the SHA-256 of the
log-odds grid bytes and of the metrics (timings and version dropped, floats as
``repr``). ``--write FILE`` stores them; ``--check FILE`` compares. The test
``tests/test_bit_identity.py`` runs the same comparison.
"""

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

DIGESTED = ("l-shape", "oblique", "paper", "round-holes")
VOLATILE = ("wall_time_s", "mapping_time_s", "simulation_time_s", "simulation_time_by_excitation_s", "gwmap_version")


def digest(name, workdir):
    from gwmap.pipeline import run
    from gwmap.scenario import resolve_scenario
    import numpy as np

    sc = resolve_scenario(name).with_model("ray")
    out = Path(workdir) / name
    metrics, _ = run(sc, out, figures=False)
    m = {k: v for k, v in metrics.items() if k not in VOLATILE}
    with np.load(out / "map.npz") as z:
        lo = np.ascontiguousarray(z["log_odds"], dtype=np.float64)
    return {
        "map_sha256": hashlib.sha256(lo.tobytes()).hexdigest(),
        "metrics_sha256": hashlib.sha256(json.dumps(m, sort_keys=True, default=repr).encode()).hexdigest(),
        "edge_f1": m.get("edge_f1"),
        "range_fit_nmse": m.get("range_fit_nmse"),
    }


def versions():
    """The numerical stack the digests were made with (floats may round differently on another)."""
    import numba
    import numpy
    import scipy

    return {"numpy": numpy.__version__, "numba": numba.__version__, "scipy": scipy.__version__}


def all_digests(names=None):
    from gwmap.scenario import builtin_scenarios

    # the four small built-ins of tests/test_bit_identity.py (deck and wall-loss are far larger)
    names = names or [n for n in sorted(builtin_scenarios()) if n in DIGESTED]
    with tempfile.TemporaryDirectory() as d:
        out = {n: digest(n, d) for n in names}
    out["versions"] = versions()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write")
    ap.add_argument("--check")
    a = ap.parse_args(argv)
    got = all_digests()
    print(json.dumps(got, indent=2))
    if a.write:
        Path(a.write).write_text(json.dumps(got, indent=2, sort_keys=True) + "\n")
    if a.check:
        want = json.loads(Path(a.check).read_text())
        bad = [n for n in want if n != "versions" and want[n] != got.get(n)]
        print(json.dumps({"identical": not bad, "differ": bad}))
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
