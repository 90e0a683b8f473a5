"""Small models shared by the test modules (import them from here, not from a test module)."""

from __future__ import annotations

import numpy as np

from apomdp.problem.model import TabularPOMDP


def tiger() -> TabularPOMDP:
    """The Tiger problem (Kaelbling, Littman & Cassandra 1998) as a :class:`TabularPOMDP`.

    - States: 0 tiger-left, 1 tiger-right; uniform initial belief ``b0 = (0.5, 0.5)``.
    - Actions: 0 listen, 1 open-left, 2 open-right; observations: 0 hear-left, 1 hear-right.
    - Listening costs -1, leaves the state unchanged and hears the tiger's side with probability
      0.85 (0.15 the other side).
    - Opening the tiger's door gives -100, the other door +10; either opening resets the tiger
      to a uniformly random side and its observation is uninformative (0.5 / 0.5).
    - Discount 0.95, so ``max |R| = 100`` and ``max |R| / (1 - gamma) = 2000``.

    Known numbers: always listening is worth exactly ``-1 / (1 - 0.95) = -20`` at every belief;
    the fully observable values are ``V_MDP(s) = 10 / (1 - 0.95) = 200``, so QMDP gives
    ``Q(b0, listen) = -1 + 0.95 * 200 = 189``; the optimal value at ``b0`` is about 19.371
    (APPL SARSOP brackets it in [19.3711, 19.3721]).
    """
    t = np.zeros((3, 2, 2))
    t[0] = np.eye(2)
    t[1:] = 0.5
    z = np.zeros((3, 2, 2))
    z[0] = [[0.85, 0.15], [0.15, 0.85]]
    z[1:] = 0.5
    r = np.array([[-1.0, -100.0, 10.0], [-1.0, 10.0, -100.0]])
    return TabularPOMDP(t, r, z, 0.95)
