"""The built-in scenarios, after the paper's Sec. 4.1: five user/robot/world variables with three
levels each (S1-S5) and eight robot actions (A1-A8).

- ``reduced``: satisfaction and volume (S1, S2), actions ask_question, volume_up, volume_down; a
  random ``V(s)`` per trial (the paper's Table 1 and Figs. 3-6).
- ``full``: S1-S5 and A1-A8 (243 states, 8 actions); random ``V(s)`` per trial (Fig. 7).
- ``real``: S1-S3 and A1-A5 with ``V(s) = 10 * satisfaction`` (the real-user trials, Fig. 8).

Standard exploration benchmarks are scenarios too (:func:`riverswim`, :func:`sixarms`,
:func:`chain`). They are MDPs with a known reward ``R(s, a)`` and fixed, unknown dynamics
``T``: the agent is given ``R`` and learns ``T``; evaluation uses the true expected reward per
step, and the oracle plans on the true ``T``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.problem.values import ValueFunction
from apomdp.scenarios.scenario import Scenario

FloatArray = NDArray[np.float64]

#: The paper's variables S1..S5, each with levels 1..3.
PAPER_VARIABLES = ("satisfaction", "volume", "distance", "health", "time_of_day")
#: The paper's actions A1..A8.
PAPER_ACTIONS = (
    "ask_question",
    "move_forward",
    "move_back",
    "volume_up",
    "volume_down",
    "give_food",
    "give_candy",
    "do_nothing",
)


def _paper_space(n_vars: int) -> StateSpace:
    return StateSpace(PAPER_VARIABLES[:n_vars], (3,) * n_vars)


def reduced() -> Scenario:
    """S1-S2 (satisfaction, volume), 3 actions, random ``V(s)`` per trial."""
    return Scenario(
        "reduced",
        _paper_space(2),
        ActionSpace(("ask_question", "volume_up", "volume_down")),
        description="paper Sec. 4.1.1, reduced variant (Table 1, Figs. 3-6)",
    )


#: What each of the paper's actions may change in the ``full`` scenario (:data:`PAPER_ACTIONS`
#: -> variable names of :data:`PAPER_VARIABLES`): every action but ``do_nothing`` may change the
#: user's satisfaction, and the one variable it physically acts on; no action changes the time of
#: day.
FULL_EFFECTS = {
    "ask_question": ("satisfaction",),
    "move_forward": ("satisfaction", "distance"),
    "move_back": ("satisfaction", "distance"),
    "volume_up": ("satisfaction", "volume"),
    "volume_down": ("satisfaction", "volume"),
    "give_food": ("satisfaction", "health"),
    "give_candy": ("satisfaction", "health"),
    "do_nothing": (),
}


def full() -> Scenario:
    """S1-S5, A1-A8 (243 states, 8 actions), random ``V(s)`` per trial.

    Its ``effects`` are :data:`FULL_EFFECTS` (they structure population users only; no
    learner reads them, so the paper's users and results are unchanged).
    """
    space = _paper_space(5)
    effects = tuple(tuple(space.variable_index(v) for v in FULL_EFFECTS[a]) for a in PAPER_ACTIONS)
    return Scenario(
        "full",
        space,
        ActionSpace(PAPER_ACTIONS),
        description="paper Sec. 4.1, Fig. 7",
        effects=effects,
    )


def real() -> Scenario:
    """S1-S3, A1-A5 with ``V(s) = 10 * satisfaction`` (the real-user trials)."""
    space = _paper_space(3)
    return Scenario(
        "real",
        space,
        ActionSpace(PAPER_ACTIONS[:5]),
        (ValueFunction.from_expression(space, "10*satisfaction"),),
        (1.0,),
        description="paper Sec. 4.1.2, real-user variant (Fig. 8)",
    )


def riverswim() -> Scenario:
    """RiverSwim (Strehl & Littman 2008), as parameterised by Osband, Russo & Van Roy (2013).

    Six states in a row (the agent starts at the left end), two actions. *left* swims with
    the current and always moves one state left (staying at the left end). *right* swims
    against it: from an inner state it moves right with probability 0.35, stays with 0.6 and
    drifts left with 0.05; at the left end it moves right with 0.6 and stays with 0.4; at the
    right end it stays with 0.6 and drifts left with 0.4. Rewards: ``R(s_1, left) = 5/1000``
    and ``R(s_6, right) = 1``, zero elsewhere. (Strehl & Littman's own numbers are 0.3 / 0.6 /
    0.1, 0.7 / 0.3 at the ends, rewards 5 and 10,000 and a start in ``s_1`` or ``s_2``; the
    normalised variant above is the one used by the posterior-sampling literature.)
    """
    n = 6
    t = np.zeros((2, n, n))
    for s in range(n):
        t[0, s, max(s - 1, 0)] = 1.0
    t[1, 0, 0], t[1, 0, 1] = 0.4, 0.6
    for s in range(1, n - 1):
        t[1, s, s - 1], t[1, s, s], t[1, s, s + 1] = 0.05, 0.6, 0.35
    t[1, n - 1, n - 2], t[1, n - 1, n - 1] = 0.4, 0.6
    r = np.zeros((n, 2))
    r[0, 0] = 5.0 / 1000.0
    r[n - 1, 1] = 1.0
    return Scenario(
        "riverswim",
        StateSpace(("position",), (n,)),
        ActionSpace(("left", "right")),
        description="RiverSwim (Strehl & Littman 2008; Osband et al. 2013 parameters)",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


#: SixArms: probability of entering room ``i`` from the hub with arm ``i``, and the reward in it.
SIXARMS_ENTRY = (1.0, 0.15, 0.10, 0.05, 0.03, 0.01)
SIXARMS_REWARD = (50.0, 133.0, 300.0, 800.0, 1660.0, 6000.0)


def sixarms() -> Scenario:
    """SixArms (Strehl & Littman 2008): a hub and six rooms, six actions.

    From the hub (the start), arm ``i`` enters room ``i`` with probability
    ``p = (1, 0.15, 0.10, 0.05, 0.03, 0.01)[i]`` and otherwise stays in the hub (reward 0).
    In room ``i >= 2`` arm ``i`` keeps the agent there with reward
    ``(133, 300, 800, 1660, 6000)[i - 2]`` and every other arm returns it to the hub (reward
    0); room 1 keeps the agent with reward 50 under every arm but the fifth, which returns it
    to the hub. The rich rooms are the hardest to enter.
    """
    n, arms = 7, 6
    t = np.zeros((arms, n, n))
    r = np.zeros((n, arms))
    for i, p in enumerate(SIXARMS_ENTRY):
        t[i, 0, i + 1] += p
        t[i, 0, 0] += 1.0 - p
    for a in range(arms):
        if a == 4:
            t[a, 1, 0] = 1.0
        else:
            t[a, 1, 1] = 1.0
            r[1, a] = SIXARMS_REWARD[0]
        for room in range(2, n):
            if a == room - 1:
                t[a, room, room] = 1.0
                r[room, a] = SIXARMS_REWARD[room - 1]
            else:
                t[a, room, 0] = 1.0
    return Scenario(
        "sixarms",
        StateSpace(("room",), (n,)),
        ActionSpace(tuple(f"arm{i + 1}" for i in range(arms))),
        description="SixArms (Strehl & Littman 2008)",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


def chain(slip: float = 0.2) -> Scenario:
    """Chain (Dearden, Friedman & Russell 1998): five states, actions *a* and *b*.

    *a* moves one state forward with reward 0, and at the last state stays there with reward
    10; *b* returns to the first state with reward 2. With probability ``slip`` (0.2) the
    agent slips and the other action happens (with its reward). The agent starts in the
    first state. The rewards given to the agent are the expected ones:
    ``R(s, a) = 0.8 r(s, a) + 0.2 r(s, b)`` and vice versa.
    """
    n = 5
    t = np.zeros((2, n, n))
    reward_a = np.array([0.0, 0.0, 0.0, 0.0, 10.0])
    reward_b = np.full(n, 2.0)
    forward = np.minimum(np.arange(n) + 1, n - 1)
    effect = np.zeros((2, n, n))
    effect[0, np.arange(n), forward] = 1.0
    effect[1, :, 0] = 1.0
    t[0] = (1 - slip) * effect[0] + slip * effect[1]
    t[1] = (1 - slip) * effect[1] + slip * effect[0]
    r = np.stack(
        [(1 - slip) * reward_a + slip * reward_b, (1 - slip) * reward_b + slip * reward_a],
        axis=1,
    )
    return Scenario(
        "chain",
        StateSpace(("position",), (n,)),
        ActionSpace(("a", "b")),
        description="Chain (Dearden, Friedman & Russell 1998), slip 0.2",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


BUILTIN = {
    "reduced": reduced,
    "full": full,
    "real": real,
    "riverswim": riverswim,
    "sixarms": sixarms,
    "chain": chain,
}


def builtin(name: str) -> Scenario:
    """A built-in scenario by name."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValidationError(
            "scenario",
            f"unknown scenario {name!r} (built-in: {', '.join(BUILTIN)}, or a .toml file)",
        ) from None
