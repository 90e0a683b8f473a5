"""A user study run end to end with scripted participants, through the real HTTP service.

    python examples/scripted_study.py                      # the paper's study: 7 participants
    python examples/scripted_study.py examples/studies/isvr-vs-svr.toml --participants 14
    python examples/scripted_study.py --url http://127.0.0.1:8000 --out my-study

Without ``--url`` it starts ``apomdp serve`` on a free port with a fresh database. Then it
creates the study, enrols the participants (the design assigns their conditions), plays every
participant's sessions over HTTP until each is complete, imports their Godspeed answers, and
writes the export (``steps.csv``, ``participants.csv``, Parquet) and the report (``index.html``
with Fig. 8 per condition and the statistics) under ``--out``.

Each scripted participant is a person of the paper's real scenario (satisfaction, volume,
distance; 3 levels each) with dislikes of its own: one volume (too quiet or too loud) and one
distance (too far or too close). Its satisfaction drifts towards how much at ease it is (3 away
from both, 2 at one of them, 1 at both); a question raises it when at ease and lowers it
otherwise; the robot's moves and volume changes act as named, except that now and then (its
``noise``) the person does not react at all. So every participant rewards a different policy,
and the robot has to learn which one, as in the paper's study.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apomdp.client import Client
from apomdp.studies.export import StudyData, write_export
from apomdp.studies.instruments import GODSPEED
from apomdp.studies.report import write_report
from apomdp.studies.simulated import simulated_series

HERE = Path(__file__).resolve().parent
PAPER = HERE / "studies" / "paper-real-users.toml"


@dataclass
class ScriptedParticipant:
    """A person of the real scenario who is put off by one volume and one distance."""

    volume: int  # the volume level it dislikes (1: too quiet, or 3: too loud)
    distance: int  # the distance level it dislikes (1: too far, or 3: too close)
    noise: float  # how often it does not react at all
    rng: np.random.Generator
    state: list[int] = field(default_factory=lambda: [2, 2, 2])  # satisfaction, volume, distance

    def react(self, action: str) -> list[int]:
        """The state the robot's action leads to."""
        s, v, d = self.state
        if self.rng.random() >= self.noise:
            if action == "move_forward":
                d = min(3, d + 1)
            elif action == "move_back":
                d = max(1, d - 1)
            elif action == "volume_up":
                v = min(3, v + 1)
            elif action == "volume_down":
                v = max(1, v - 1)
            bothered = int(v == self.volume) + int(d == self.distance)
            target = 3 - bothered  # at ease unless the robot is at a level it dislikes
            if action == "ask_question":  # a question engages it when at ease, irks it if not
                target = min(3, target + 1) if bothered == 0 else max(1, target - 1)
            if s != target and self.rng.random() < 0.7:
                s += 1 if target > s else -1
        self.state = [s, v, d]
        return list(self.state)


def participant(k: int, seed: int) -> ScriptedParticipant:
    """The ``k``-th scripted participant (its own dislikes, noise and start)."""
    rng = np.random.default_rng([seed, k])
    volume, distance = (int(x) for x in rng.choice([1, 3], size=2))
    p = ScriptedParticipant(volume, distance, float(rng.uniform(0.05, 0.25)), rng)
    p.state = [int(rng.integers(1, 4)), int(rng.integers(1, 4)), int(rng.integers(1, 4))]
    return p


def run_session(client: Client, session: str, person: ScriptedParticipant) -> int:
    """Step one session until it is complete; returns its steps."""
    steps = 0
    while True:
        reply = client.step(session, person.state)
        steps += 1
        if reply.complete:
            return steps
        person.react(reply.action_name)


def godspeed_csv(sheets: dict[str, float], seed: int) -> str:
    """Scripted Godspeed answers: each participant's attitude (higher when it was kept more
    satisfied, plus a disposition of its own) shows in every item, with some noise per item;
    the reverse-coded item is answered the other way round."""
    rng = np.random.default_rng(seed)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["participant", *GODSPEED.items])
    for pid, satisfaction in sheets.items():
        attitude = 3.0 + 1.5 * (satisfaction - 2.0) + rng.normal(0, 0.8)
        answers = []
        for item in GODSPEED.items:
            x = int(np.clip(round(attitude + rng.normal(0, 0.5)), 1, 5))
            answers.append(6 - x if item in GODSPEED.reverse else x)
        w.writerow([pid, *answers])
    return out.getvalue()


@contextlib.contextmanager
def local_service(db: Path) -> Iterator[str]:
    """``apomdp serve`` on a free port with database ``db``; yields its URL."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "apomdp.server", "--port", "0", "--db", str(db)],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        url = None
        for line in proc.stderr:
            m = re.search(r"listening on (http://\S+) ", line)
            url = m.group(1) if m else url
            if "ready:" in line:
                break
        if url is None:
            raise RuntimeError("the service did not start")
        yield url
    finally:
        proc.terminate()
        proc.wait(20)


def run(study_file: Path, url: str, out: Path, participants: int | None, simulate: int) -> Path:
    """Run the study with scripted participants; returns the report's index page."""
    out.mkdir(parents=True, exist_ok=True)
    with Client(url) as client:
        study = client.create_study(study_file)
        name = study["name"]
        count = participants or study["planned"]
        satisfaction: dict[str, float] = {}
        for k in range(1, count + 1):
            pid = f"P{k:02d}"
            enrolled = client.enrol(name, pid)
            person = participant(k, study["seed"])
            seen = []
            for s in enrolled["sessions"]:
                run_session(client, s["id"], person)
                seen += [r["observation"][0] for r in client.history(s["id"])["records"]]
            satisfaction[pid] = float(np.mean(seen))
            print(f"{pid}: {', '.join(enrolled['conditions'])}, mean satisfaction "
                  f"{satisfaction[pid]:.2f}")  # fmt: skip
        if "godspeed" in study["questionnaires"]:
            client.import_answers(name, godspeed_csv(satisfaction, study["seed"]), "godspeed")
        data = StudyData.from_json(client.export_study(name))
    write_export(data, out / "export", url)
    steps = data.spec.length.steps or 40
    simulated = None
    if simulate:
        simulated = {
            c: simulated_series(data.spec, c, simulate, steps, workers=None)
            for c in data.spec.condition_names
        }
    return write_report(data, out / "report", url, simulated).index


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("study", nargs="?", type=Path, default=PAPER, help="the study file")
    parser.add_argument("--url", default=None, help="a running service (default: start one)")
    parser.add_argument("--out", type=Path, default=Path("scripted-study"), help="output folder")
    parser.add_argument("--participants", type=int, default=None, help="default: the planned")
    parser.add_argument("--simulate", type=int, default=1000, help="simulated users per condition")
    args = parser.parse_args()
    started = time.perf_counter()
    if args.url is None:
        with tempfile.TemporaryDirectory() as tmp, local_service(Path(tmp) / "study.db") as url:
            index = run(args.study, url, args.out, args.participants, args.simulate)
    else:
        index = run(args.study, args.url, args.out, args.participants, args.simulate)
    print(f"report: {index} ({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
