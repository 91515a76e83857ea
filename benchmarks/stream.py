"""Streamed drives end to end on the emulated card. Prints ``BENCH <name> <value> <unit>`` lines.

A 10-minute and a 30-minute ``long-drive`` are compiled as ``ytgen compile`` does by default
(``auto``: streamed, since neither fits inline) and run through ytgen's own link code (upload,
the run with its feeder and heartbeat) on an emulated card homed by its homing program, on a
virtual-time line at 19 200 baud (every byte costs its line time). Printed per drive: the
records fed, the smallest and the 1st-percentile margin (how long before the card would have
run dry a record arrived), records late, retries, the run's status, the wall time, and the
analysis of the run (its time and the worst leg's following error).

``python benchmarks/stream.py [--short]`` (``--short``: the 10-minute drive only).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from cueing.motion import long_drive
from yterm_gen.compiler.build import CompileOptions, compile_file
from yterm_gen.emulator.session import run_emulated
from yterm_gen.simulate import motion_csv


def main() -> None:
    drives = [("10min", 600.0)] + ([] if "--short" in sys.argv else [("30min", 1800.0)])
    for label, seconds in drives:
        with tempfile.TemporaryDirectory() as tmp:
            motion = Path(tmp) / f"drive{label}.csv"
            motion_csv(long_drive(seconds, 0.01)).write(motion)
            compiled = compile_file(motion, CompileOptions())
            data = compiled.manifest["contour"]["data"]
            print(f"BENCH stream_{label}_strategy {data['strategy']} -")
            print(f"BENCH stream_{label}_records {data['count']} records")
            print(f"BENCH stream_{label}_feed_chars_per_s {data['feed']['chars_per_s']:.0f} chars/s  "
                  f"# worst record {data['feed']['worst_window_use']:.0%} of its window")
            t0 = time.perf_counter()
            run = run_emulated(compiled, Path(tmp) / "run", daq=False)
            wall = time.perf_counter() - t0
            feed = run.get("feed") or {}
            print(f"BENCH stream_{label}_status {run['status']} -")
            print(f"BENCH stream_{label}_fed {feed.get('records')} records")
            print(f"BENCH stream_{label}_late {feed.get('late')} records")
            print(f"BENCH stream_{label}_retries {feed.get('retries')} -")
            print(f"BENCH stream_{label}_margin_min {1000 * (feed.get('margin_min_s') or 0):.1f} ms")
            print(f"BENCH stream_{label}_margin_p01 {1000 * (feed.get('margin_p01_s') or 0):.1f} ms")
            print(f"BENCH stream_{label}_run_wall {wall:.1f} s  # card time {run['duration_s']:.0f} s")
            from yterm_gen import api

            t0 = time.perf_counter()
            analysis = api.analyze(Path(tmp) / "run")
            errors = analysis.summary["runs"][0]["following_error_m"]
            worst = max(v["rms"] for v in errors.values())
            print(f"BENCH stream_{label}_analyze {time.perf_counter() - t0:.1f} s  # worst leg following error "
                  f"{1000 * worst:.2f} mm rms")


if __name__ == "__main__":
    main()
