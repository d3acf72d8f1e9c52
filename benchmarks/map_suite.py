"""Generated benchmark suite: map many seeded plates and print the summary as JSON.

Plates and paths come from seeds (``gwmap.suite``); the *tune* split (seeds
1000-1999) is the only data any constant may be chosen on, the *test* split
(2000-2999) is what the README reports. Writes ``suite.json`` (one row of
metrics per case), ``summary.json`` (medians and 10th percentiles of the edge
measures per model, step, direction count and sweep value) and ``suite.png``
into ``--out``.

    python benchmarks/map_suite.py --split tune --n 10 --steps 10 --directions 3 --model ray --out /tmp/suite
    python benchmarks/map_suite.py --split tune --n 20 --sweep transducer.receiver_offset_mm=30,40,50
"""

import argparse
import json
from pathlib import Path
import sys
import time

import yaml


def _yaml_value(text):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not a YAML value ({exc.problem})") from None


def parse_set(text):
    """``key=value`` -> (key, YAML-parsed value)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--set {text!r}: give key=value, e.g. transducer.receiver_offset_mm=30")
    return key.strip(), _yaml_value(value)


def split_top_level(text):
    """Split at commas outside brackets: ``30,[0, 90],50`` -> ['30', '[0, 90]', '50']."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return out + [cur]


def parse_sweep(text):
    """``key=v1,v2,...`` -> (key, [values])."""
    key, sep, values = text.partition("=")
    if not sep or not key or not values:
        raise argparse.ArgumentTypeError(f"--sweep {text!r}: give key=v1,v2,..., e.g. robot.step_mm=5,10,20")
    return key.strip(), [_yaml_value(v) for v in split_top_level(values)]


def build_parser():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("tune", "test"), default="tune", help="seed split (default tune)")
    ap.add_argument("--n", type=int, default=10, help="number of plates: the split's first N seeds")
    ap.add_argument("--steps", type=float, nargs="+", default=[5, 10, 20], help="scan steps [mm]")
    ap.add_argument("--directions", type=int, nargs="+", default=[3, 12], help="direction counts (3: 0/45/90 deg; n: n over 180 deg)")
    ap.add_argument("--model", nargs="+", choices=("ray", "fdtd"), default=["ray"], help="forward model(s)")
    ap.add_argument("--set", dest="overrides", type=parse_set, action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override for every case (repeatable; YAML value)")
    ap.add_argument("--sweep", type=parse_sweep, default=None, metavar="KEY=V1,V2,...", help="compare these values of one key")
    ap.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="folder for suite.json, summary.json, suite.png")
    return ap


def main(argv=None):
    a = build_parser().parse_args(argv)
    from gwmap.errors import GwmapError
    from gwmap.suite import directions_for, run_suite, save_suite_figure, split_seeds, summarize

    try:
        seeds = split_seeds(a.split, a.n)
        directions = [directions_for(n) for n in a.directions]
        t0 = time.perf_counter()

        def progress(done, total):
            print(f"\r{done}/{total} cases, {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr, flush=True)

        rows = run_suite(seeds, steps=a.steps, directions=directions, model=a.model, overrides=dict(a.overrides),
                         out=a.out, workers=a.workers, sweep=a.sweep, progress=progress)  # fmt: skip
        print(file=sys.stderr)
        summary = summarize(rows)
        summary.update(split=a.split, seeds=[seeds[0], seeds[-1]] if seeds else [], wall_time_s=time.perf_counter() - t0)
        if a.out is not None:
            save_suite_figure(rows, a.out / "suite.png")
    except GwmapError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
