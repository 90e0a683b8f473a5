"""Where the tests find the standard .pomdp problems (import from here, not from a test module).

``$APOMDP_BENCHMARKS`` names the folder; default ``../shared/benchmarks`` beside the repository.
Tests that need it are skipped when it is missing.
"""

from __future__ import annotations

import os
from pathlib import Path

BENCHMARKS = Path(
    os.environ.get(
        "APOMDP_BENCHMARKS", Path(__file__).resolve().parents[2] / "shared" / "benchmarks"
    )
)
