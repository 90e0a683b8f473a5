"""apomdp: the αPOMDP technique for user-adaptive social robots, as a fast Python library.

The public API re-exported here covers the core (spaces, value functions, learning, rewards,
models, beliefs, policies), the solvers and the αPOMDP agent. See the README for a tour.
"""

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every, Growing, Never, from_period
from apomdp.core.belief import PointBeliefSmoothing, update
from apomdp.core.learning import TransitionCounts
from apomdp.core.model import TabularPOMDP, identity_observations
from apomdp.core.policy import AlphaVectorPolicy
from apomdp.core.rewards import ISVR, MSVR, SVR, FixedReward, StateValueFamily, StateValueReward
from apomdp.core.spaces import ActionSpace, StateSpace
from apomdp.core.transitions import DenseTransitions, TransitionOperator, entropy_bits
from apomdp.core.values import ValueFunction, parse_linear_form
from apomdp.errors import ApomdpError, ParseError, ValidationError
from apomdp.solvers.mdp import MDPSolution, PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPResult, QMDPSolver

__version__ = "0.1.0"

__all__ = [
    "ISVR",
    "MSVR",
    "SVR",
    "ActionSpace",
    "AlphaPOMDPAgent",
    "AlphaVectorPolicy",
    "ApomdpError",
    "DenseTransitions",
    "Every",
    "FixedReward",
    "Growing",
    "MDPSolution",
    "Never",
    "ParseError",
    "PointBeliefSmoothing",
    "PolicyIteration",
    "QMDPResult",
    "QMDPSolver",
    "StateSpace",
    "StateValueFamily",
    "StateValueReward",
    "TabularPOMDP",
    "TransitionCounts",
    "TransitionOperator",
    "ValidationError",
    "ValueFunction",
    "ValueIteration",
    "__version__",
    "entropy_bits",
    "from_period",
    "identity_observations",
    "parse_linear_form",
    "update",
]
