"""How long SIGTERM takes to stop the service while a long solve runs (issue 33, item 3).

Starts ``python -m apomdp.server`` (this checkout, or ``--src``) on a fresh database and sends a
create whose solve is long but admitted: the issue's create made only of in-range values
(``full``, value iteration with ``vi_tolerance = 1e-300``, ``discount = 0.9999999999``,
``replan = "sync"``) with ``vi_max_iterations = 200000`` (an estimated 10 to 20 s; the issue's
``10**7`` is refused at once now, see ``bench_heavy_creates.py``; ``--ruinous`` sends it with
a solve budget large enough to admit it). Waits 3 s, times a health probe, sends SIGTERM and
prints how long the process took to exit (at most ``--wait`` seconds) and what the create got.

Run:  python benchmarks/bench_shutdown.py [--src /tmp/base] [--wait 60] [--ruinous]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import httpx

from bench_heavy_creates import HEAVY, RUINOUS
from serving import ROOT, host_port, probe_health, start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=ROOT, help="the source tree to serve")
    ap.add_argument("--wait", type=float, default=60.0, help="longest wait for the exit (s)")
    ap.add_argument("--ruinous", action="store_true", help="the issue's create, admitted")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; server from {args.src}")
    body = RUINOUS if args.ruinous else HEAVY
    extra = ["--solve-budget", "100000"] if args.ruinous else []
    with tempfile.TemporaryDirectory() as d:
        proc, url = start(args.src, Path(d) / "s.db", extra)
        answer: list[str] = []

        def create() -> None:
            try:
                r = httpx.post(f"{url}/v1/sessions", json=body, timeout=args.wait + 30)
                answer.append(f"{r.status_code} {r.text[:200]}")
            except httpx.HTTPError as e:
                answer.append(type(e).__name__)

        creating = threading.Thread(target=create, daemon=True)
        creating.start()
        time.sleep(3.0)
        t = probe_health(*host_port(url), timeout=10.0)
        print("health during the solve: " + ("failed" if t is None else f"200 in {t * 1e3:.0f} ms"))
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(args.wait)
            print(f"SIGTERM -> exit {proc.returncode} in {time.monotonic() - t0:.1f} s")
        except subprocess.TimeoutExpired:
            print(f"SIGTERM -> still running after {args.wait:g} s (killed)")
            proc.kill()
            proc.wait()
        creating.join(10)
        print(f"the create in flight got: {answer[0] if answer else 'no answer'}")


if __name__ == "__main__":
    main()
