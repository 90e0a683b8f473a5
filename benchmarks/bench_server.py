"""Load benchmark of the policy service on loopback (issue 5).

Starts ``python -m apomdp.server`` on a free port with a fresh SQLite store (or uses
``--url``), creates one session per client (``full`` scenario, 243 states x 8 actions, ISVR,
t_c = 1, background re-planning by default) and lets every client step its session as fast as
the server answers, with random observations. Prints throughput and step latency percentiles
measured at the clients, and how many background re-plans ran meanwhile.

The load generator is a lean asyncio HTTP/1.1 client (keep-alive, one connection per client)
so that it costs little CPU next to the server on a small machine; ``--client httpx`` uses
threads with :class:`apomdp.client.Client` instead.

``--compare SRC`` measures a change: it runs the same load against this checkout's server and
against the one of source tree ``SRC`` (say ``git worktree add /tmp/base HEAD~1``), in
``--pairs`` interleaved pairs, and prints the median of the paired differences. On a shared
machine whose speed drifts, only such pairs tell code from machine state.

Run:  python benchmarks/bench_server.py [--quick] [--clients 16] [--steps 2000]
      python benchmarks/bench_server.py --clients 64 --rate 600 --steps 300
      python benchmarks/bench_server.py --server-arg=--planner-threads=2   # threads, not processes
      python benchmarks/bench_server.py --clients 16 --steps 500 --compare /tmp/base --pairs 6
      python benchmarks/bench_server.py --server-arg=--store=postgresql://u@127.0.0.1:5432/db
      python benchmarks/bench_server.py --postgres --replicas 2 --clients 64 --rate 600
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_in_process(config: dict[str, object], clients: int, steps: int) -> tuple[float, float]:
    """The same load without HTTP: ``clients`` threads stepping a :class:`SessionService`
    directly. Returns (steps/s, CPU ms per step)."""
    from apomdp.service.sessions import SessionService
    from apomdp.service.store import Store

    with tempfile.TemporaryDirectory() as tmp:
        svc = SessionService(Store(Path(tmp) / "in-process.sqlite3"))
        try:
            sids = [svc.create({**config, "seed": i}) for i in range(clients)]
            space = svc.session(sids[0]).scenario.space

            def client(i: int) -> None:
                rng = np.random.default_rng(i)
                for k in rng.integers(0, space.n_states, steps):
                    svc.step(sids[i], space.state(int(k)))

            threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
            t0, c0 = time.perf_counter(), time.process_time()
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        finally:
            svc.close()
    return clients * steps / wall, cpu / (clients * steps) * 1e3


def process_cpu(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` and its threads (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children_cpu(pid: int) -> float:
    """CPU seconds of the live child processes of ``pid`` (the planner worker processes) and
    of its children already waited for (Linux /proc)."""
    total = 0.0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                total += process_cpu(int(stat.parent.name))
        except OSError:
            continue
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return total + (int(fields[13]) + int(fields[14])) / os.sysconf("SC_CLK_TCK")


def start_profile(pid: int, out: Path) -> subprocess.Popen[bytes] | None:
    """py-spy sampling the server's threads into ``out`` (collapsed stacks), if installed."""
    spy = Path(sys.executable).with_name("py-spy")
    if not spy.exists():
        print("--profile: py-spy is not installed (pip install py-spy); no profile")
        return None
    cmd = [str(spy), "record", "--pid", str(pid), "--format", "raw", "--output", str(out),
           "--rate", "200", "--nonblocking", "--gil"]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _frame(text: str) -> str:
    """``function (file.py)`` of a py-spy frame ``function (path/file.py:line)``."""
    where = text.rsplit("/", 1)[-1].rstrip(")").split(":")[0]
    return f"{text.split(' (')[0]} ({where})"


def print_profile(text: str, top: int = 16) -> None:
    """Where the server's samples went: the share of samples whose stack holds each frame."""
    if not text:
        print("--profile: py-spy wrote nothing")
        return
    inclusive: dict[str, int] = {}
    own: dict[str, int] = {}
    total = 0
    for line in text.splitlines():
        stack, _, count = line.rpartition(" ")
        n = int(count)
        total += n
        frames = [_frame(f) for f in stack.split(";")]
        for f in set(frames):
            inclusive[f] = inclusive.get(f, 0) + n
        own[frames[-1]] = own.get(frames[-1], 0) + n
    print(f"server profile: {total} samples of the thread holding the GIL (py-spy); share in")
    planning = next((n for f, n in inclusive.items() if f.startswith("Session._plan_job ")), 0)
    print(
        f"  {100 * planning / total:5.1f}%  background re-planning (Session._plan_job: the "
        "solves on threads, or only the hand-off to worker processes)"
    )
    shown = [
        kv for kv in sorted(inclusive.items(), key=lambda kv: -kv[1]) if "bootstrap" not in kv[0]
    ]
    for frame, n in shown[:top]:
        print(f"  {100 * n / total:5.1f}%  {frame}")
    print("where they were (the innermost frame):")
    for frame, n in sorted(own.items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {100 * n / total:5.1f}%  {frame}")


def start_server(
    db: Path, extra: list[str], src: Path | None = None
) -> tuple[subprocess.Popen[str], str]:
    """``python -m apomdp.server`` on a free port: this checkout's, or the package under
    ``src/`` of the source tree ``src`` (another commit's worktree, for ``--compare``)."""
    where = [] if any(a.startswith("--store") for a in extra) else ["--db", str(db)]
    cmd = [sys.executable, "-m", "apomdp.server", "--port", "0", *where, *extra]
    env = None
    if src is not None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(src / "src"), *sys.path])}
    proc = subprocess.Popen(
        cmd,
        cwd=src or ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()
    m = re.search(r"listening on (http://\S+) ", line)
    if not m:
        proc.kill()
        raise SystemExit(f"server did not start: {line}{proc.stderr.read()}")
    threading.Thread(target=proc.stderr.read, daemon=True).start()
    return proc, m.group(1)


class Connection:
    """One keep-alive HTTP/1.1 connection (enough for this server's JSON replies)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, host: str):
        self.reader, self.writer, self.host = reader, writer, host

    @classmethod
    async def open(cls, url: str) -> Connection:
        u = urlsplit(url)
        reader, writer = await asyncio.open_connection(u.hostname, u.port)
        return cls(reader, writer, f"{u.hostname}:{u.port}")

    async def request(self, method: str, path: str, body: object = None) -> tuple[int, object]:
        data = b"" if body is None else json.dumps(body).encode()
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: {self.host}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {len(data)}\r\n\r\n"
        )
        self.writer.write(head.encode() + data)
        status_line = await self.reader.readline()
        status = int(status_line.split()[1])
        length = 0
        while True:
            line = await self.reader.readline()
            if line in (b"\r\n", b""):
                break
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        payload = await self.reader.readexactly(length) if length else b""
        return status, (json.loads(payload) if payload else None)

    def close(self) -> None:
        self.writer.close()


async def run_async(
    url: str | list[str],
    config: dict[str, object],
    clients: int,
    steps: int,
    rate: float | None = None,
) -> dict:
    """Every client steps its session; back to back, or (``rate``) at Poisson arrival times.

    With ``rate`` (steps/s offered by all clients together) each client's steps arrive as a
    Poisson process of rate ``rate / clients``; a step's latency runs from its arrival time,
    so a step that waits for the previous reply of its robot counts that wait too.
    """
    start = asyncio.Event()
    t_start = [0.0]
    ready: list[int] = []
    spans: list[float] = []

    urls = [url] if isinstance(url, str) else url

    async def client(i: int) -> tuple[str, list[float]]:
        conn = await Connection.open(urls[i % len(urls)])  # (replicas: clients spread)
        status, created = await conn.request("POST", "/v1/sessions", config)
        assert status == 201, created
        sid = created["id"]  # type: ignore[index]
        _, info = await conn.request("GET", f"/v1/sessions/{sid}")
        levels = list(info["variables"].values())  # type: ignore[index]
        rng = np.random.default_rng(i)
        obs = rng.integers(1, np.array(levels) + 1, size=(steps, len(levels))).tolist()
        gaps = rng.exponential(clients / rate, size=steps) if rate else np.zeros(steps)
        spans.append(float(gaps.sum()))
        lat = []
        ready.append(i)
        await start.wait()
        due = t_start[0]
        for o, gap in zip(obs, gaps, strict=True):
            due += gap
            now = time.perf_counter()
            if rate and due > now:
                await asyncio.sleep(due - now)
            t0 = due if rate else time.perf_counter()
            status, reply = await conn.request(
                "POST", f"/v1/sessions/{sid}/step", {"observation": o}
            )
            lat.append(time.perf_counter() - t0)
            assert status == 200, reply
        conn.close()
        return sid, lat

    tasks = [asyncio.ensure_future(client(i)) for i in range(clients)]
    while len(ready) < clients:  # every session created before the clock starts
        await asyncio.sleep(0.01)
    t0 = t_start[0] = time.perf_counter()
    start.set()
    results = await asyncio.gather(*tasks)
    wall = time.perf_counter() - t0
    return {
        "wall": wall,
        "span": max(spans) if rate else 0.0,
        "sessions": [r[0] for r in results],
        "lat": [r[1] for r in results],
    }


def run_httpx(url: str, config: dict[str, object], clients: int, steps: int) -> dict:
    from apomdp.client import Client

    out: list[tuple[str, list[float]]] = [("", [])] * clients

    def client(i: int) -> None:
        with Client(url) as c:
            sid = c.create_session(**config)
            levels = list(c.get(sid)["variables"].values())
            rng = np.random.default_rng(i)
            obs = rng.integers(1, np.array(levels) + 1, size=(steps, len(levels))).tolist()
            lat = []
            for o in obs:
                t0 = time.perf_counter()
                c.step(sid, o)
                lat.append(time.perf_counter() - t0)
            out[i] = (sid, lat)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {"wall": wall, "sessions": [o[0] for o in out], "lat": [o[1] for o in out]}


def measure(args: argparse.Namespace, config: dict[str, object], src: Path | None = None) -> dict:
    """One load run against a fresh server (of this checkout, or of source tree ``src``), or
    against ``--url``; its figures (steps/s, latency percentiles in ms, CPU ms per step)."""
    tmp = tempfile.TemporaryDirectory()
    proc = None
    procs: list[subprocess.Popen[str]] = []
    url = args.url
    urls = [url]
    if url is None:
        extra = list(args.server_arg)
        if args.postgres:
            extra.append(f"--store={args.postgres.new_database()}")
        for _ in range(args.replicas):
            p, u = start_server(Path(tmp.name) / "bench.sqlite3", extra, src)
            procs.append(p)
            urls.append(u)
        urls = urls[1:]
        proc, url = procs[0], urls[0]
    spy = None
    try:
        cpu0 = sum(process_cpu(p.pid) for p in procs) if procs else None
        kids0 = sum(children_cpu(p.pid) for p in procs)
        own0 = os.times()
        if args.profile and proc is not None:
            spy = start_profile(proc.pid, Path(tmp.name) / "profile.txt")
        if args.client == "asyncio":
            res = asyncio.run(run_async(urls, config, args.clients, args.steps, args.rate))
        else:
            res = run_httpx(url, config, args.clients, args.steps)
        cpu1 = sum(process_cpu(p.pid) for p in procs) if procs else None
        kids1 = sum(children_cpu(p.pid) for p in procs)
        own1 = os.times()
        profile = None
        if spy is not None:
            spy.send_signal(2)
            spy.wait(60)
            out = Path(tmp.name) / "profile.txt"
            profile = out.read_text() if out.exists() else ""
        from apomdp.client import Client

        versions = []
        for i, sid in enumerate(res["sessions"]):  # (at the replica that served it)
            with Client(urls[i % len(urls)]) as c:
                versions.append(c.get(sid)["policy_version"])
                c.delete(sid)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(30)
        tmp.cleanup()
    lat = np.concatenate([np.asarray(x) for x in res["lat"]]) * 1e3
    total = lat.size
    p50, p90, p99 = np.percentile(lat, [50, 90, 99])
    m = {
        "total": total,
        "wall": res["wall"],
        "span": res["span"] if args.rate else 0.0,
        "steps_s": total / res["wall"],
        "p50": p50,
        "p90": p90,
        "p99": p99,
        "max": lat.max(),
        "replans": sum(v - 1 for v in versions),
        "profile": profile,
    }
    if cpu0 is not None and cpu1 is not None:
        m["main_ms"] = (cpu1 - cpu0) / total * 1e3
        m["workers_ms"] = (kids1 - kids0) / total * 1e3
        m["client_ms"] = (own1.user + own1.system - own0.user - own0.system) / total * 1e3
    return m


def report(args: argparse.Namespace, m: dict) -> None:
    """Print one run's figures (see :func:`measure`)."""
    total = m["total"]
    print(
        f"steps {total} in {m['wall']:.2f} s: {m['steps_s']:.0f} steps/s; latency ms "
        f"p50 {m['p50']:.2f}  p90 {m['p90']:.2f}  p99 {m['p99']:.2f}  max {m['max']:.2f}"
    )
    if args.rate:
        print(
            f"the arrivals span {m['span']:.2f} s (the last robot's schedule): the server "
            f"finished {m['wall'] - m['span']:.2f} s after the last arrival"
        )
    replans = m["replans"]
    print(
        f"background re-plans installed: {replans} ({replans / total:.2f} per step; "
        "coalesced when steps arrive faster than solves)"
    )
    if "main_ms" in m:
        main_ms, workers_ms, client_ms = m["main_ms"], m["workers_ms"], m["client_ms"]
        server_ms = main_ms + workers_ms
        cores = os.cpu_count() or 1
        print(
            f"CPU per step: server {server_ms:.2f} ms (its main process {main_ms:.2f} ms, "
            f"planner worker processes {workers_ms:.2f} ms), load generator {client_ms:.2f} ms; "
            f"on {cores} cores: at most {1e3 * cores / (server_ms + client_ms):.0f} steps/s if "
            f"the server used every core (the GIL keeps its main process near "
            f"{1e3 / main_ms:.0f} steps/s)"
        )
        if not args.rate:
            print(
                f"{args.clients} clients back to back wait about clients / throughput = "
                f"{args.clients / m['steps_s'] * 1e3:.1f} ms per step (Little's law)"
            )


#: The figures ``--compare`` pairs, with their units.
PAIRED = (("steps_s", "steps/s"), ("p50", "ms"), ("p99", "ms"), ("main_ms", "ms CPU"))


def compare(args: argparse.Namespace, config: dict[str, object], other: Path) -> None:
    """``--pairs`` runs of this checkout's server and of ``other``'s, interleaved (the order
    alternates from pair to pair), and the median of the paired differences of each figure.

    A shared machine's speed can drift by tens of percent within minutes; runs taken one
    after the other then compare machine states, not code. Pairs of adjacent runs see the
    same state, and alternating which goes first cancels a steady drift.
    """
    rows = []
    firsts = []
    for k in range(args.pairs):
        order = [("this", None), ("other", other)]
        if k % 2:
            order.reverse()
        got = {name: measure(args, config, src) for name, src in order}
        rows.append(got)
        firsts.append(order[0][0])
        nan = float("nan")
        cells = "  ".join(
            f"{key} {got['this'].get(key, nan):.2f} vs {got['other'].get(key, nan):.2f}"
            for key, _ in PAIRED
        )
        print(f"pair {k + 1} ({order[0][0]} first): this vs {other.name}: {cells}", flush=True)
    print(f"median over {len(rows)} pairs of (this - {other}):")
    for key, unit in PAIRED:
        diffs = [r["this"][key] - r["other"][key] for r in rows if key in r["this"]]
        if not diffs:
            continue
        base = float(np.median([r["other"][key] for r in rows]))
        d = float(np.median(diffs))
        wins = sum(x > 0 for x in diffs)
        print(
            f"  {key:8s} {d:+9.3f} {unit} ({100 * d / base:+.1f} % of {base:.3f}); this higher in "
            f"{wins} of {len(diffs)} pairs (sign test p = {sign_test(wins, len(diffs)):.2f})"
        )
    if "main_ms" in rows[0]["this"]:
        order_ms = [
            r[first]["main_ms"] - r["other" if first == "this" else "this"]["main_ms"]
            for r, first in zip(rows, firsts, strict=True)
        ]
        print(
            f"  (the first run of a pair less the second, main process CPU: median "
            f"{float(np.median(order_ms)):+.3f} ms; alternating the order cancels it)"
        )


def sign_test(wins: int, n: int) -> float:
    """Two-sided sign-test p-value of ``wins`` of ``n`` pairs going one way (ties count as
    losses): how often pure noise splits pairs at least this unevenly."""
    tail = min(wins, n - wins)
    p = 2 * sum(math.comb(n, k) for k in range(tail + 1)) / 2**n
    return min(1.0, p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clients", type=int, default=16, help="concurrent clients (default 16)")
    ap.add_argument(
        "--rate",
        type=float,
        default=None,
        help="steps/s offered by all clients together, as Poisson arrivals (default: back to "
        "back); e.g. --clients 64 --rate 600",
    )
    ap.add_argument("--steps", type=int, default=2000, help="steps per client (default 2000)")
    ap.add_argument("--quick", action="store_true", help="4 clients x 200 steps")
    ap.add_argument("--scenario", default="full", help="scenario (default full)")
    ap.add_argument("--replan-every", type=int, default=1, help="t_c (default 1)")
    ap.add_argument("--sync", action="store_true", help="sync re-planning instead of background")
    ap.add_argument("--client", choices=("asyncio", "httpx"), default="asyncio")
    ap.add_argument("--url", default=None, help="use a running server instead of starting one")
    ap.add_argument("--server-arg", action="append", default=[], help="extra server option")
    ap.add_argument(
        "--in-process",
        action="store_true",
        help="also run the same load without HTTP (threads calling the session service), to "
        "tell the HTTP stack's cost from the step's",
    )
    ap.add_argument(
        "--profile",
        action="store_true",
        help="sample the server with py-spy during the load (pip install py-spy) and print "
        "where its time goes",
    )
    ap.add_argument(
        "--compare",
        metavar="SRC",
        default=None,
        help="also run the server of source tree SRC (e.g. a git worktree of another commit), "
        "in interleaved pairs, and print the median paired differences",
    )
    ap.add_argument("--pairs", type=int, default=6, help="pairs of runs for --compare (6)")
    ap.add_argument(
        "--postgres",
        action="store_true",
        help="store the sessions on a throwaway PostgreSQL cluster (tests/postgres.py: initdb, "
        "a free port), a fresh database per run, instead of SQLite",
    )
    ap.add_argument(
        "--replicas",
        type=int,
        default=1,
        help="start this many servers on one PostgreSQL database (with --postgres), the "
        "clients spread over them (default 1)",
    )
    args = ap.parse_args()
    if args.replicas < 1 or (args.replicas > 1 and not args.postgres):
        ap.error("--replicas: at least 1; more than one needs --postgres (a shared database)")
    cluster = None
    if args.postgres:
        sys.path.insert(0, str(ROOT))
        from tests.postgres import start_postgres

        cluster = start_postgres()
        args.postgres = next(cluster)
    if args.compare is not None:
        if args.url is not None:
            ap.error("--compare starts both servers itself: leave out --url")
        if not (Path(args.compare) / "src" / "apomdp").is_dir():
            ap.error(f"--compare: {args.compare} has no src/apomdp (give a source tree)")
        if args.pairs < 1:
            ap.error(f"--pairs: must be at least 1, got {args.pairs}")
    if args.quick:
        args.clients, args.steps = 4, 200
    config: dict[str, object] = {
        "scenario": args.scenario,
        "reward": "isvr",
        "replan_every": args.replan_every,
        "replan": "sync" if args.sync else "background",
        "seed": 0,
    }
    try:
        import httptools  # noqa: F401

        parser = "httptools"
    except ImportError:
        parser = "h11"
    print(
        f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python "
        f"{platform.python_version()}, uvicorn HTTP parser {parser}, load average "
        f"{os.getloadavg()[0]:.2f}"
    )
    print(
        f"{args.clients} clients x {args.steps} steps, scenario {args.scenario}, ISVR, "
        f"t_c = {args.replan_every}, {config['replan']} re-planning, {args.client} client"
        + (f", {args.rate:g} steps/s offered (Poisson)" if args.rate else ", back to back")
        + (f"; server options {' '.join(args.server_arg)}" if args.server_arg else "")
        + (f"; PostgreSQL, {args.replicas} replica(s)" if args.postgres else "; SQLite")
    )
    try:
        run(args, config)
    finally:
        if cluster is not None:
            with contextlib.suppress(StopIteration):
                next(cluster)


def run(args: argparse.Namespace, config: dict[str, object]) -> None:
    """The runs :func:`main` asked for, and their report."""
    if args.compare is not None:
        compare(args, config, Path(args.compare))
        return
    m = measure(args, config)
    report(args, m)
    if args.in_process:
        from apomdp.cli.blas import limit_blas_threads

        limit_blas_threads()
        rate, cpu_ms = run_in_process(config, args.clients, args.steps)
        print(
            f"without HTTP (in process, {args.clients} threads): {rate:.0f} steps/s, "
            f"{cpu_ms:.2f} ms CPU per step"
        )
    if m["profile"] is not None:
        print_profile(m["profile"])
    print(f"target p99 < 20 ms: {'met' if m['p99'] < 20 else 'NOT met'}")


if __name__ == "__main__":
    main()
