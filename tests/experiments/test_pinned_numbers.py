"""Numbers the project printed before the redesign of issue 10, pinned: the same seed must keep
giving exactly these statistics (``apomdp simulate --trials 40 --iterations 60 --seed 3 --json``
for each reward), whatever the code's shape. A change that alters them must say so."""

from __future__ import annotations

import pytest

from apomdp.cli.main import build_parser
from apomdp.cli.options import condition_from_args
from apomdp.experiments.runner import run_condition

#: reward -> (t_3 mean, R_c mean, final H(T) mean, true impact mean), printed by the code of
#: commit cfdc277 (before the redesign).
PINNED = {
    "isvr": (65.04166666666667, 56.341335300770574, 0.692567224273956, 25.325),
    "msvr": (52.041666666666664, 79.59170423663899, 0.5221719347488673, 15.862512121808999),
    "beb": (71.08333333333333, 17.944894608154705, 1.7135558830150983, 27.225),
    "psrl": (69.16666666666667, 259.24591128166287, 1.4097897677589315, 30.0),
    "isvr-ig": (72.5, 18.804656821114083, 1.6983479013742495, 27.1),
    "rmax": (65.0, 803.45, 0.7892562943360082, 31.15),
    "egreedy": (55.95833333333333, 11.928996426785316, 2.273569382524566, 24.15),
}
ARGS = ["--trials", "40", "--iterations", "60", "--seed", "3"]


def summary(*argv: str) -> tuple[float, ...]:
    cond = condition_from_args(build_parser().parse_args(["simulate", *ARGS, *argv]))
    s = run_condition(cond, workers=1).summary()
    keys = ("top3_percent", "cumulative_reward", "final_entropy", "true_impact")
    return tuple(s[k].mean for k in keys)


@pytest.mark.parametrize("reward", sorted(PINNED))
def test_strategies_give_the_pinned_numbers(reward):
    assert summary("--reward", reward) == PINNED[reward]


def test_noisy_observation_and_factored_learning_give_the_pinned_numbers():
    assert summary("--observation-accuracy", "0.9")[:3] == (
        55.45833333333333,
        81.26277766513802,
        1.3987745880756868,
    )
    got = summary("--scenario", "full", "--trials", "6", "--iterations", "80", "--factored",
                  "--reward", "beb")  # fmt: skip
    assert got[:3] == (0.8333333333333334, 866.5950693380715, 4.648148031194175)
