"""Published numbers of the paper's Table 1 (1000 trials x 100 iterations, reduced scenario).

Each entry is ``(mean, std)``; ``t`` is seconds per trial of the original implementation and
``t_3`` is in percent.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One published row of Table 1."""

    solver: str
    reward: str
    iterations: int
    replan_every: int
    cumulative_reward: tuple[float, float]
    trial_seconds: tuple[float, float]
    top3_percent: tuple[float, float]
    final_entropy: tuple[float, float]


TABLE1: tuple[PaperRow, ...] = (
    PaperRow(
        "qmdp", "svr", 100, 1, (15.164, 71.247), (1160.456, 585.176), (58.814, 32.752), (2.4, 0.459)
    ),
    PaperRow(
        "qmdp",
        "svr",
        100,
        20,
        (18.016, 73.132),
        (105.912, 29.719),
        (51.438, 31.714),
        (2.403, 0.445),
    ),
    PaperRow(
        "qmdp",
        "isvr",
        100,
        1,
        (96.448, 127.955),
        (1477.554, 410.262),
        (71.069, 19.727),
        (0.697, 0.477),
    ),
    PaperRow(
        "qmdp",
        "isvr",
        100,
        20,
        (56.281, 111.467),
        (145.815, 9.093),
        (35.009, 17.185),
        (1.301, 0.377),
    ),
    PaperRow(
        "qmdp",
        "msvr",
        100,
        1,
        (92.642, 70.935),
        (1579.666, 364.688),
        (56.858, 24.222),
        (0.439, 0.444),
    ),
    PaperRow(
        "qmdp", "msvr", 100, 20, (53.172, 55.49), (180.573, 29.628), (35.034, 16.29), (1.282, 0.379)
    ),
    PaperRow(
        "sarsop",
        "svr",
        100,
        1,
        (17.054, 72.459),
        (929.113, 181.598),
        (59.318, 32.256),
        (2.419, 0.459),
    ),
    PaperRow(
        "sarsop", "svr", 100, 20, (14.797, 69.72), (86.376, 12.59), (49.324, 30.746), (2.379, 0.448)
    ),
    PaperRow(
        "sarsop",
        "isvr",
        100,
        1,
        (100.709, 126.883),
        (2246.031, 35082.49),
        (70.589, 19.313),
        (0.669, 0.467),
    ),
    PaperRow(
        "sarsop",
        "isvr",
        100,
        20,
        (67.367, 109.899),
        (88.36, 7.483),
        (34.561, 16.506),
        (1.283, 0.366),
    ),
    PaperRow(
        "sarsop",
        "msvr",
        100,
        1,
        (91.859, 66.424),
        (1183.665, 84.448),
        (55.056, 25.558),
        (0.425, 0.422),
    ),
    PaperRow(
        "sarsop",
        "msvr",
        100,
        20,
        (55.047, 55.485),
        (113.89, 47.13),
        (33.687, 16.248),
        (1.288, 0.372),
    ),
)


def paper_row(solver: str, reward: str, replan_every: int) -> PaperRow | None:
    """The published row for a condition, if the paper has one."""
    for row in TABLE1:
        if (row.solver, row.reward, row.replan_every) == (solver, reward, replan_every):
            return row
    return None
