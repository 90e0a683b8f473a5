"""How a trial's random numbers are laid out (shared by the simulator, the service and the
conductor, so that a session with ``seed`` and ``spawn_key = [i]`` meets trial ``i``'s draws).

Trial ``i`` of root seed ``seed`` draws from ``Generator(PCG64(SeedSequence(seed,
spawn_key=(i,))))``, in this order: the user profile, the start state, the value functions
(when the scenario does not fix them) and the MSVR weights. Strategies that act or plan at
random (epsilon-greedy, posterior sampling) draw from a second stream, the child
``SeedSequence(seed, spawn_key=(i, 0))``, so they never shift the draws of the users or of the
value functions: the oracle and every strategy meet the same users and the same ``V(s)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from apomdp.scenarios import Scenario

FloatArray = NDArray[np.float64]

#: Random value functions are integers drawn uniformly from this closed range (the original).
RANDOM_VALUE_RANGE = (1, 100)


def draw_random_functions(
    generators: Sequence[np.random.Generator], n_functions: int, n_states: int
) -> FloatArray:
    """``K`` random integer value functions per trial, ``(B, K, S)``, in ``RANDOM_VALUE_RANGE``."""
    lo, hi = RANDOM_VALUE_RANGE
    return np.stack(
        [g.integers(lo, hi + 1, size=(n_functions, n_states)) for g in generators]
    ).astype(np.float64)


def draw_values(
    generators: Sequence[np.random.Generator], scenario: Scenario, n_functions: int
) -> tuple[FloatArray, FloatArray]:
    """Per-trial ``V_k`` ``(B, K, S)`` and weights ``(B, K)``.

    Fixed scenario values are repeated; otherwise each trial draws ``K`` integer functions in
    ``RANDOM_VALUE_RANGE`` and, for ``K > 1``, weights ``rand(K)`` normalised to sum to one.
    """
    b = len(generators)
    if not scenario.random_values:
        v = np.broadcast_to(scenario.value_array(), (b, *scenario.value_array().shape)).copy()
        w = np.broadcast_to(np.asarray(scenario.weights), (b, len(scenario.weights))).copy()
        return v.astype(np.float64), w.astype(np.float64)
    vals = draw_random_functions(generators, n_functions, scenario.n_states)
    if n_functions == 1:
        w = np.ones((b, 1))
    else:
        raw = np.stack([g.random(n_functions) for g in generators])
        w = raw / raw.sum(axis=1, keepdims=True)
    return vals, w


def strategy_generator(seed: np.random.SeedSequence) -> np.random.Generator:
    """The second random stream of a trial: ``SeedSequence(seed, spawn_key=(i, 0))``."""
    child = np.random.SeedSequence(
        seed.entropy, spawn_key=(*seed.spawn_key, 0), pool_size=seed.pool_size
    )
    return np.random.Generator(np.random.PCG64(child))
