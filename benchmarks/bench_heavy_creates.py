"""Health and refusals while many costly creates arrive at once (issue 33, item 3).

Starts ``python -m apomdp.server`` (this checkout, or the tree ``--src``) with a fresh database
and fires ``--creates`` session creates at once, of one of two kinds:

- ``ruinous``: the issue's create made only of in-range values (``full``, value iteration with
  ``vi_tolerance = 1e-300``, ``vi_max_iterations = 10**7``, ``discount = 0.9999999999``,
  ``replan = "sync"``: about ten minutes of sweeps per solve), which the solve estimate refuses;
- ``heavy``: the costliest create the default budget admits (the same with
  ``vi_max_iterations = 200000``: an estimated 10 to 20 s per solve on an idle core).

A ruinous create is first sent alone five times (timed), then the burst. Meanwhile a
well-behaved client probes ``GET /v1/health`` on a fresh connection every 0.1 s.
Prints the creates' answers (status, time), the refusal message, the health probes' failures
and latency percentiles, and how long SIGTERM then takes to stop the server.

Run:  python benchmarks/bench_heavy_creates.py [--kind ruinous|heavy|both] [--creates 40]
      python benchmarks/bench_heavy_creates.py --src /tmp/base --kind ruinous --creates 4
"""

from __future__ import annotations

import argparse
import collections
import os
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

from serving import ROOT, host_port, percentiles, probe_health, start, stop

RUINOUS = {
    "scenario": "full", "mdp_solver": "vi", "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000, "discount": 0.9999999999, "replan": "sync",
}  # fmt: skip
HEAVY = {**RUINOUS, "vi_max_iterations": 200_000}
KINDS = {"ruinous": RUINOUS, "heavy": HEAVY}


def run(kind: str, n: int, src: Path, wait: float) -> None:
    body = KINDS[kind]
    with tempfile.TemporaryDirectory() as d:
        proc, url = start(src, Path(d) / "s.db")
        host, port = host_port(url)
        times: list[float] = []
        failed = 0
        done = threading.Event()

        def prober() -> None:
            nonlocal failed
            while not done.is_set():
                t = probe_health(host, port, timeout=10.0)
                if t is None:
                    failed += 1
                else:
                    times.append(t)
                time.sleep(0.1)

        client = httpx.Client(timeout=wait, limits=httpx.Limits(max_connections=n + 1))

        def create(_: int) -> tuple[int | str, float, str]:
            t0 = time.monotonic()
            try:
                r = client.post(f"{url}/v1/sessions", json=body)
                return r.status_code, time.monotonic() - t0, r.text
            except httpx.HTTPError as e:
                return type(e).__name__, time.monotonic() - t0, ""

        alone = ""
        if kind == "ruinous":  # one at a time first: the first create of a fresh server, then 4
            one = [create(0)[1] * 1e3 for _ in range(5)]
            alone = f"one create alone: {one[0]:.0f} ms (the first), then " + ", ".join(
                f"{ms:.0f}" for ms in one[1:]) + " ms"  # fmt: skip
        probe = threading.Thread(target=prober, daemon=True)
        probe.start()
        time.sleep(0.5)
        t0 = time.monotonic()
        with ThreadPoolExecutor(n) as pool:
            answers = list(pool.map(create, range(n)))
        elapsed = time.monotonic() - t0
        time.sleep(0.5)
        done.set()
        probe.join()
        exit_s = stop(proc)
        client.close()
    codes = collections.Counter(code for code, _, _ in answers)
    slowest = max(t for _, t, _ in answers)
    print(f"\n{kind}: {n} creates at once -> {dict(codes)} in {elapsed:.1f} s "
          f"(slowest answer {slowest * 1e3:.0f} ms)")  # fmt: skip
    if alone:
        print(f"  {alone}")
    for code in sorted(codes, key=str):  # one answer of each status
        text = next(txt for c, _, txt in answers if c == code)
        if text:
            print(f"  a {code}: {text[:400]}")
    print(f"  health: {failed} of {failed + len(times)} probes failed; {percentiles(times)}")
    shown = "killed after 30 s" if exit_s is None else f"{exit_s:.1f} s"
    print(f"  SIGTERM afterwards -> exit in {shown}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kind", choices=(*KINDS, "both"), default="both")
    ap.add_argument("--creates", type=int, default=40)
    ap.add_argument("--src", type=Path, default=ROOT, help="the source tree to serve")
    ap.add_argument("--wait", type=float, default=600.0, help="each create's timeout (s)")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; server from {args.src}")
    for kind in KINDS if args.kind == "both" else (args.kind,):
        run(kind, args.creates, args.src, args.wait)


if __name__ == "__main__":
    main()
