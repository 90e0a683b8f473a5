"""Monte-Carlo evaluation of an online planner (POMCP) on a tabular POMDP.

Each episode samples a start state from ``b0``; at every step the planner decides from its own
belief, the true next state and observation are drawn from the model (from another random
stream than the planner's), the discounted reward is collected and the planner is told the
action and the observation. An episode ends after ``horizon`` steps or in a state that every
action keeps with reward 0 (RockSample's exit, Tag's tagged states): nothing more can be earned
— or when the planner's particles cannot explain the observation (its belief lost the true
state: :class:`~apomdp.solvers.pomcp.BeliefDepletedError`), an episode then counted as
*deprived*, its return the sum so far.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.generative import TabularGenerative
from apomdp.simulation.pomdp_rollout import MAX_SEED, RolloutResult
from apomdp.solvers.pomcp import POMCP, BeliefDepletedError, BeliefUpdateCounts


@dataclass(frozen=True)
class OnlineResult:
    """An online planner's evaluation.

    Attributes
    ----------
    returns
        Mean discounted return with its 95 % half-width (``horizon``: the longest episode).
    decisions
        Decisions made in all.
    seconds_per_decision
        Wall time per decision (planning and belief updates).
    simulations_per_second
        The search's simulations per second of planning.
    beliefs
        How the planner rebuilt its beliefs (from the search, by rejection, exactly).
    deprived
        Episodes ended early because the planner's belief could not explain an observation.
    """

    returns: RolloutResult
    decisions: int
    seconds_per_decision: float
    simulations_per_second: float
    beliefs: BeliefUpdateCounts
    deprived: int = 0


def terminal_states(model: TabularGenerative) -> NDArray[np.bool_]:
    """States every action keeps with probability 1 and reward 0: an episode is over there."""
    n_s, n_a = model.n_states, model.n_actions
    rows = np.repeat(np.arange(n_a * n_s), np.diff(model.t_indptr))
    stays = np.zeros(n_a * n_s, dtype=bool)
    stays[rows[(model.t_states == rows % n_s) & (model.t_probs == 1.0)]] = True
    return np.asarray(stays.reshape(n_a, n_s).all(axis=0) & np.all(model.rewards == 0.0, axis=1))


def evaluate_online(planner: POMCP, episodes: int, seed: int = 0) -> OnlineResult:
    """Run ``episodes`` episodes of ``planner`` on its own (tabular) model.

    Parameters
    ----------
    planner
        A :class:`~apomdp.solvers.pomcp.POMCP` over a tabular model; reset at each episode,
        its horizon bounding the episode's length.
    episodes
        At least 2.
    seed
        The seed of the model's draws (``0..MAX_SEED``); the planner's own seed is its own.

    Raises
    ------
    ValidationError
        Naming ``episodes``, ``seed`` or ``model`` (a planner over a Python model).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 2:
        raise ValidationError("episodes", f"needs at least 2 episodes, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ValidationError("seed", f"must be an integer in 0..{MAX_SEED} (2^63 - 1)")
    model = planner.tabular
    if model is None:
        raise ValidationError("model", "online evaluation needs a tabular model")
    env = np.random.default_rng(seed)
    done = terminal_states(model)
    returns = np.empty(episodes)
    decisions, sims, planning, longest, deprived = 0, 0, 0.0, 0, 0
    t0 = time.perf_counter()
    for e in range(episodes):
        planner.reset()
        state = model.sample_initial(env)
        total, weight, steps = 0.0, 1.0, 0
        for _ in range(planner.horizon):
            decision = planner.plan()
            decisions += 1
            sims += decision.simulations
            planning += decision.seconds
            state, obs, reward = model.step(state, decision.action, env)
            total += weight * reward
            weight *= model.discount
            steps += 1
            if done[state]:
                break
            try:
                planner.update(decision.action, obs)
            except BeliefDepletedError:
                deprived += 1
                break
        returns[e] = total
        longest = max(longest, steps)
    wall = time.perf_counter() - t0
    std = float(returns.std(ddof=1))
    result = RolloutResult(
        float(returns.mean()), 1.959964 * std / math.sqrt(episodes), std, episodes, longest
    )
    rate = sims / planning if planning > 0 else float("nan")
    return OnlineResult(result, decisions, wall / decisions, rate, planner.belief_updates, deprived)


__all__ = ["OnlineResult", "evaluate_online", "terminal_states"]
