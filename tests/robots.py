"""Simulated robots for the fleet tests: each creates its own session (``full``) through the
Python client and steps it until told to stop, recording what was acknowledged and how long
each step took; afterwards :meth:`Robots.check_stored` compares that with the database."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

from apomdp.client import Client


class Robots:
    """``n`` robots; robot ``i`` talks to ``urls_of(i)`` (one URL or a list to fail over along).

    Use :meth:`start` (returns once every session exists), then :meth:`stop`.
    """

    def __init__(
        self, urls_of: Callable[[int], str | Sequence[str]], n: int = 6, pause: float = 0.02
    ) -> None:
        self.acked: dict[str, list[int]] = {}
        self.waits: list[float] = []
        self.errors: list[BaseException] = []
        self._urls_of, self._pause = urls_of, pause
        self._done = threading.Event()
        self._created = threading.Barrier(n + 1)
        self._threads = [threading.Thread(target=self._robot, args=(i,)) for i in range(n)]

    def _robot(self, i: int) -> None:
        try:
            with Client(self._urls_of(i), retries=100, backoff=0.05, timeout=10) as c:
                sid = c.create_session("full", seed=i, id=f"robot{i}")
                self.acked[sid] = []
                self._created.wait()
                k = 0
                while not self._done.is_set():
                    t0 = time.monotonic()
                    r = c.step(sid, [1 + k % 3, 1 + (k // 3) % 3, 1, 1, 1])
                    self.waits.append(time.monotonic() - t0)
                    self.acked[sid].append(r.step)
                    k += 1
                    time.sleep(self._pause)
        except BaseException as e:
            self.errors.append(e)
            self._created.abort()

    def start(self) -> None:
        for t in self._threads:
            t.start()
        self._created.wait()

    def stop(self) -> None:
        self._done.set()
        for t in self._threads:
            t.join(30)

    def check_stored(self, pg_url: str, min_steps: int = 20, max_wait: float = 5.0) -> None:
        """No robot failed; each session's stored steps are exactly those acknowledged, 1..n
        (none lost, none twice), at least ``min_steps``; no step waited ``max_wait`` s."""
        import psycopg

        assert self.errors == []
        with psycopg.connect(pg_url) as conn:
            stored = {
                sid: [int(s) for (s,) in conn.execute(
                    "SELECT step FROM steps WHERE session = %s ORDER BY step", (sid,))]
                for sid in self.acked
            }  # fmt: skip
        for sid, steps in self.acked.items():
            assert steps == list(range(1, len(steps) + 1))  # each acknowledged once, in order
            assert stored[sid] == steps  # stored exactly as acknowledged
            assert len(steps) > min_steps
        assert max(self.waits) < max_wait  # every session served again within it
