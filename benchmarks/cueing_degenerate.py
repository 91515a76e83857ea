"""The objective against cueings that carry no information about the vehicle. Prints
``BENCH <name> <value> <unit>`` lines.

For every bundled motion: J (docs/cueing.md, "The objective"; 1 = as good as the best cueing that
knows nothing of the vehicle's time course) of standing still, held tilts of either sign and axis
(ramps of the baseline's family and one between them), band-limited tilt noise (three amplitudes,
three seeds), a bang-bang 3 deg tilt that follows the sign of the vehicle's force, tilt-only and
translation-only parameter files of the washout and the SSC, the bundled washout and SSC, and the
reverse of each of the last two kinds. The cases are those of
tests/test_honest_indicators.py (the test asserts the ones that must be >= 1); then the
baseline's kind per motion.

    BENCH <motion>_<kind>_<case> <J> 1
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_honest_indicators import MOTIONS, degenerate_cases


def main() -> None:
    for motion in MOTIONS:
        with tempfile.TemporaryDirectory() as tmp:
            cases = degenerate_cases(motion, Path(tmp))
        for kind, values in cases.items():
            for name, j in values.items():
                key = re.sub(r"[^a-z0-9.+-]+", "_", f"{motion}_{kind}_{name}".lower()).strip("_")
                print(f"BENCH {key} {j:.4f} 1", flush=True)


if __name__ == "__main__":
    main()
