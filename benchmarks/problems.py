"""Where the benchmark scripts find the standard .pomdp problems and APPL's reference values.

``$APOMDP_BENCHMARKS`` names the folder; default ``../shared/benchmarks`` beside the repository.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

BENCH = Path(
    os.environ.get(
        "APOMDP_BENCHMARKS", Path(__file__).resolve().parents[2] / "shared" / "benchmarks"
    )
)


def references() -> dict[str, Any]:
    """APPL's reference values (``references.json`` in :data:`BENCH`), by problem file.

    A missing or unreadable file ends the script with one line on stderr and exit code 2.
    """
    path = BENCH / "references.json"
    try:
        refs: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        reason = e.strerror if isinstance(e, OSError) else f"not JSON ({e})"
        print(f"benchmarks: cannot read {path}: {reason} (set $APOMDP_BENCHMARKS)", file=sys.stderr)
        raise SystemExit(2) from None
    return refs
