"""Command-line start-up. Prints ``BENCH <name> <value> <unit>`` lines.

``ytgen --help`` as a whole process, the best of five (target 0.1 s): the commands import what
they use when they run. ytgen's bytecode is cached first, as an installed wheel has it.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parent))
from timing import bytecode_cached, ytgen_process_times


def main() -> None:
    bytecode_cached()
    times = ytgen_process_times(["--help"], 5)
    print(f"BENCH cli_help_seconds {times[0]:.3f} s  # median {times[2]:.3f}")


if __name__ == "__main__":
    main()
