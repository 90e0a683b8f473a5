"""Large ``.pomdp`` files read sparse and solved (issue 29, item 1): RockSample(5,7) and (7,8).

For each problem, writes the file with :func:`apomdp.formats.write_rocksample` (RockSample(7,8)
with the rock positions of :data:`apomdp.formats.ROCKSAMPLE_ROCKS`; (5,7) has no standard set
there, so its rocks are drawn with seed 0 and the bounds are not APPL's instance's), then in a
fresh process reads it (the dense ``T`` would need 2.9 GiB and 47.6 GiB to read: the reader
holds it sparse), solves it with SARSOP for ``--seconds`` and prints the read time, the
bounds, the alpha vectors and the process's peak resident memory.

APPL's figures for comparison (its own instances, 60 CPU-seconds): RockSample(5,7) bounds
[21.28, 25.20] at 187 MB; RockSample(7,8) (from its .pomdpx) [21.11, 24.57] at 411 MB.

Run:  python benchmarks/bench_sparse_models.py [--seconds 60] [--problems 5,7 7,8]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, resource, sys, time
from apomdp.cli.blas import limit_blas_threads
limit_blas_threads()
from apomdp.formats import read_pomdp
from apomdp.solvers.sarsop import SARSOPSolver, compile_kernels
compile_kernels()
t0 = time.perf_counter()
model = read_pomdp(sys.argv[1]).model
read = time.perf_counter() - t0
after_read = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
res = SARSOPSolver(timeout=float(sys.argv[2])).solve(model)
print(json.dumps({
    "model": type(model).__name__, "states": model.n_states, "nnz": getattr(model, "nnz", None),
    "read_s": read, "read_peak_mb": after_read, "lower": res.lower, "upper": res.upper,
    "seconds": res.seconds, "vectors": res.policy.n_vectors,
    "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=60.0, help="SARSOP's time per problem")
    ap.add_argument("--problems", nargs="+", default=["5,7", "7,8"], help="n,k pairs")
    args = ap.parse_args()
    from apomdp.formats import ROCKSAMPLE_ROCKS, write_rocksample

    py = platform.python_version()
    print(f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python {py}")
    with tempfile.TemporaryDirectory() as tmp:
        for pair in args.problems:
            n, k = (int(x) for x in pair.split(","))
            path = Path(tmp) / f"RockSample_{n}_{k}.pomdp"
            write_rocksample(path, n, k, ROCKSAMPLE_ROCKS.get((n, k)))
            size = path.stat().st_size / 2**20
            out = subprocess.run(
                [sys.executable, "-c", CHILD, str(path), str(args.seconds)],
                capture_output=True, text=True,
            )  # fmt: skip
            if out.returncode != 0:
                print(f"RockSample({n},{k}): failed: {out.stderr.strip().splitlines()[-1]}")
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"RockSample({n},{k}): {r['states']} states, file {size:.1f} MB; read as "
                f"{r['model']} ({r['nnz']:,} transition probabilities) in {r['read_s']:.2f} s, "
                f"peak {r['read_peak_mb']:.0f} MB; SARSOP {r['seconds']:.0f} s: bounds "
                f"[{r['lower']:.2f}, {r['upper']:.2f}], {r['vectors']} alpha vectors; "
                f"peak memory {r['peak_mb']:.0f} MB"
            )


if __name__ == "__main__":
    main()
