"""The shipped examples run: the paper's study with seven scripted participants through the real
HTTP service, and its Fig. 8 looks like the paper's.

The figure is written where the tests' output is kept (``$APOMDP_TEST_OUTPUT``, default
``.test-output/`` in the checkout), to be looked at as a picture.
"""

from __future__ import annotations

import csv
import importlib.util
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import start_server

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
OUTPUT = Path(os.environ.get("APOMDP_TEST_OUTPUT", ROOT / ".test-output"))


def _example(name: str):  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def test_the_papers_study_with_seven_scripted_participants_gives_a_fig8_like_the_papers(
    tmp_path: Path,
):
    pytest.importorskip("matplotlib")
    srv = start_server(tmp_path / "study.db")
    try:
        example = _example("scripted_study")
        index = example.run(example.PAPER, srv.url, tmp_path / "out", None, 200)
    finally:
        srv.stop()
    page = index.read_text()
    assert "7 of 7 planned" in page and "200 simulated users" in page
    with open(tmp_path / "out" / "export" / "steps.csv", newline="") as f:
        steps = list(csv.DictReader(f))
    sessions = sorted({r["session"] for r in steps})
    assert len(sessions) == 7 and len(steps) == 7 * 40
    cum = np.array([np.cumsum([float(r["reward"]) for r in steps if r["session"] == s])
                    for s in sessions])  # fmt: skip
    h = np.array([[float(r["mean_entropy"]) for r in steps if r["session"] == s] for s in sessions])
    ranks = np.array([[sum(int(r["value_rank"]) == k for r in steps if r["session"] == s)
                       for k in (1, 2, 3)] for s in sessions])  # fmt: skip
    # Fig. 8: the cumulative reward rises, the entropy of the learned model falls, and the
    # steps are skewed to the valuable states (rank 1 = the best satisfaction).
    mean_r = cum.mean(axis=0)
    assert mean_r[-1] > mean_r[0] and mean_r[-1] > mean_r[19]
    assert np.all(np.diff(h.mean(axis=0)) < 0)
    per_rank = ranks.mean(axis=0)
    assert per_rank[0] > per_rank[2] and per_rank[0] > 40 / 3
    figure = tmp_path / "out" / "report" / "figures" / "fig8-isvr.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    OUTPUT.mkdir(parents=True, exist_ok=True)
    shutil.copy(figure, OUTPUT / "fig8-paper-real-users.png")
    shutil.copy(index, OUTPUT / "study-report.html")
