"""Where the benchmark scripts find the standard .pomdp problems and APPL's reference values.

``$APOMDP_BENCHMARKS`` names the folder; default ``../shared/benchmarks`` beside the repository.
"""

from __future__ import annotations

import os
from pathlib import Path

BENCH = Path(
    os.environ.get(
        "APOMDP_BENCHMARKS", Path(__file__).resolve().parents[2] / "shared" / "benchmarks"
    )
)
