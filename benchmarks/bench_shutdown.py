"""How long SIGTERM takes to stop the service while a ruinous solve runs (issue 33, item 3).

Starts ``python -m apomdp.server`` (this checkout, or ``--src``) on a fresh database, sends the
issue's create made only of in-range values (``full``, ``mdp_solver = "vi"``, ``vi_tolerance
= 1e-300``, ``vi_max_iterations = 10000000``, ``discount = 0.9999999999``, ``replan =
"sync"``: minutes of value iteration on a worker thread), waits 3 s, times a health probe,
sends SIGTERM and prints how long the process took to exit (at most ``--wait`` seconds).

Run:  python benchmarks/bench_shutdown.py [--src /tmp/base] [--wait 60]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
RUINOUS = {
    "scenario": "full", "mdp_solver": "vi", "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000, "discount": 0.9999999999, "replan": "sync",
}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=ROOT, help="the source tree to serve")
    ap.add_argument("--wait", type=float, default=60.0, help="longest wait for the exit (s)")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; server from {args.src}")
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "PYTHONPATH": str(args.src / "src")}
        env.pop("APOMDP_TOKEN", None)
        cmd = [sys.executable, "-m", "apomdp.server", "--port", "0", "--db", f"{d}/s.db"]
        proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        url = ""
        for line in proc.stderr:
            m = re.search(r"listening on (http://\S+) ", line)
            url = m.group(1) if m else url
            if "ready:" in line:
                break
        stderr = proc.stderr
        threading.Thread(target=stderr.read, daemon=True).start()

        def create() -> None:
            try:
                r = httpx.post(f"{url}/v1/sessions", json=RUINOUS, timeout=args.wait + 30)
                print(f"the ruinous create answered {r.status_code}")
            except httpx.HTTPError as e:
                print(f"the ruinous create: {type(e).__name__}")

        threading.Thread(target=create, daemon=True).start()
        time.sleep(3.0)
        t0 = time.monotonic()
        health = httpx.get(f"{url}/v1/health", timeout=10)
        ms = (time.monotonic() - t0) * 1e3
        print(f"health during the solve: {health.status_code} in {ms:.0f} ms")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(args.wait)
            print(f"SIGTERM -> exit {proc.returncode} in {time.monotonic() - t0:.1f} s")
        except subprocess.TimeoutExpired:
            print(f"SIGTERM -> still running after {args.wait:g} s (killed)")
            proc.kill()
            proc.wait()


if __name__ == "__main__":
    main()
