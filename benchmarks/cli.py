"""Command-line start-up. Prints ``BENCH <name> <value> <unit>`` lines.

``ytgen --help`` as a whole process, the best of five (target 0.1 s): the commands import what
they use when they run. ytgen's bytecode is cached first, as an installed wheel has it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parent))
from timing import bytecode_cached


def main() -> None:
    bytecode_cached()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "yterm_gen", "--help"], capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    print(f"BENCH cli_help_seconds {min(times):.3f} s  # median {sorted(times)[2]:.3f}")


if __name__ == "__main__":
    main()
