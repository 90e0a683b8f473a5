"""apomdp: the αPOMDP technique for user-adaptive social robots, as a fast Python library.

What a user reaches for is importable from here:

- the agent and its loop: :class:`AlphaPOMDPAgent` (``start``, ``act``, ``observe``),
  :class:`AgentSetup` and :func:`build_agent`, re-plan schedules (:class:`Every`,
  :class:`Never`, :class:`Growing`), belief updaters (:class:`ExactObservation`, the paper's;
  :class:`NoisyObservation`);
- the model: :class:`StateSpace`, :class:`ActionSpace`, :class:`ValueFunction`,
  :class:`ValueTables`, the rewards :func:`SVR`, :func:`ISVR`, :func:`MSVR` and
  :class:`FixedReward`, the learners :class:`TransitionCounts` and :class:`Learning`;
- POMDPs and solvers: :class:`TabularPOMDP`, :class:`AlphaVectorPolicy`, :class:`QMDPSolver`,
  :class:`SARSOPSolver` and :class:`PBVISolver` (imported on first use: importing apomdp does
  not load the compiled kernels), :func:`read_pomdp` and :func:`write_pomdp`;
- experiments: :class:`Scenario` and :func:`load_scenario` (a built-in name or a ``.toml``
  file), :class:`Condition` and :func:`run_condition`.

See the README for a tour.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.agent.agent import AlphaPOMDPAgent
    from apomdp.agent.schedule import Every, Growing, Never, from_period
    from apomdp.agent.setup import AgentSetup, build_agent
    from apomdp.beliefs.bayes import PointBeliefSmoothing
    from apomdp.beliefs.updaters import ExactObservation, NoisyObservation
    from apomdp.errors import ApomdpError, ParseError, ValidationError
    from apomdp.experiments.condition import Condition
    from apomdp.experiments.runner import ConditionResult, run_condition
    from apomdp.formats.pomdp_file import read_pomdp, write_pomdp
    from apomdp.learning.counts import TransitionCounts
    from apomdp.learning.learners import Learning
    from apomdp.policies.alpha_vectors import AlphaVectorPolicy
    from apomdp.problem.model import TabularPOMDP
    from apomdp.problem.spaces import ActionSpace, StateSpace
    from apomdp.problem.transitions import DenseTransitions, TransitionOperator
    from apomdp.problem.values import ValueFunction, ValueTables
    from apomdp.rewards.state_value import (
        ISVR,
        MSVR,
        SVR,
        FixedReward,
        StateValueFamily,
        StateValueReward,
    )
    from apomdp.scenarios import Scenario, load_scenario
    from apomdp.solvers.mdp import PolicyIteration, ValueIteration
    from apomdp.solvers.pbvi import PBVISolver
    from apomdp.solvers.qmdp import QMDPSolver
    from apomdp.solvers.sarsop import SARSOPSolver

__version__ = "0.1.0"

#: Where each public name lives; imported on first access, so ``import apomdp`` (and every
#: ``apomdp`` command that does not need a name) loads neither numpy's heavy parts, scipy nor the
#: compiled kernels.
_LAZY = {
    "ActionSpace": "apomdp.problem.spaces",
    "AgentSetup": "apomdp.agent.setup",
    "AlphaPOMDPAgent": "apomdp.agent.agent",
    "AlphaVectorPolicy": "apomdp.policies.alpha_vectors",
    "ApomdpError": "apomdp.errors",
    "Condition": "apomdp.experiments.condition",
    "ConditionResult": "apomdp.experiments.runner",
    "DenseTransitions": "apomdp.problem.transitions",
    "Every": "apomdp.agent.schedule",
    "ExactObservation": "apomdp.beliefs.updaters",
    "FixedReward": "apomdp.rewards.state_value",
    "Growing": "apomdp.agent.schedule",
    "ISVR": "apomdp.rewards.state_value",
    "Learning": "apomdp.learning.learners",
    "MSVR": "apomdp.rewards.state_value",
    "Never": "apomdp.agent.schedule",
    "NoisyObservation": "apomdp.beliefs.updaters",
    "PBVISolver": "apomdp.solvers.pbvi",
    "ParseError": "apomdp.errors",
    "PointBeliefSmoothing": "apomdp.beliefs.bayes",
    "PolicyIteration": "apomdp.solvers.mdp",
    "QMDPSolver": "apomdp.solvers.qmdp",
    "SARSOPSolver": "apomdp.solvers.sarsop",
    "SVR": "apomdp.rewards.state_value",
    "Scenario": "apomdp.scenarios",
    "StateSpace": "apomdp.problem.spaces",
    "StateValueFamily": "apomdp.rewards.state_value",
    "StateValueReward": "apomdp.rewards.state_value",
    "TabularPOMDP": "apomdp.problem.model",
    "TransitionCounts": "apomdp.learning.counts",
    "TransitionOperator": "apomdp.problem.transitions",
    "ValidationError": "apomdp.errors",
    "ValueFunction": "apomdp.problem.values",
    "ValueIteration": "apomdp.solvers.mdp",
    "ValueTables": "apomdp.problem.values",
    "build_agent": "apomdp.agent.setup",
    "from_period": "apomdp.agent.schedule",
    "load_scenario": "apomdp.scenarios",
    "read_pomdp": "apomdp.formats.pomdp_file",
    "run_condition": "apomdp.experiments.runner",
    "write_pomdp": "apomdp.formats.pomdp_file",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'apomdp' has no attribute {name!r}")


__all__ = [
    "ISVR",
    "MSVR",
    "SVR",
    "ActionSpace",
    "AgentSetup",
    "AlphaPOMDPAgent",
    "AlphaVectorPolicy",
    "ApomdpError",
    "Condition",
    "ConditionResult",
    "DenseTransitions",
    "Every",
    "ExactObservation",
    "FixedReward",
    "Growing",
    "Learning",
    "Never",
    "NoisyObservation",
    "PBVISolver",
    "ParseError",
    "PointBeliefSmoothing",
    "PolicyIteration",
    "QMDPSolver",
    "SARSOPSolver",
    "Scenario",
    "StateSpace",
    "StateValueFamily",
    "StateValueReward",
    "TabularPOMDP",
    "TransitionCounts",
    "TransitionOperator",
    "ValidationError",
    "ValueFunction",
    "ValueIteration",
    "ValueTables",
    "__version__",
    "build_agent",
    "from_period",
    "load_scenario",
    "read_pomdp",
    "run_condition",
    "write_pomdp",
]
