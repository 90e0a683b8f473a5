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
- the model learned across users: :class:`PopulationPrior` and :func:`fit_population_prior`
  (:class:`PooledPrior`, :class:`MixturePrior`), factored counts :class:`FactoredCounts`;
- policies on disk: :func:`read_policy`, :func:`write_policy` (APPL's XML, or JSON), and a
  ``.pomdp`` file's parsed form :class:`PomdpFile`;
- simulation and experiments: :class:`Scenario` and :func:`load_scenario` (a built-in name or a
  ``.toml`` file), the episode loop :func:`run_episodes` (:class:`EpisodeBatch`),
  :func:`evaluate_policy` on a known POMDP, :class:`Condition` and :func:`run_condition`
  (:class:`LocalRunner`, :class:`RayRunner`), spec files :func:`load_spec` / :func:`paper_spec`
  (:class:`ExperimentSpec`), :func:`run_grid`, stored results :func:`load_run` and their
  report :func:`build_report`;
- the robot side: the session service :class:`SessionService` (its reply :class:`StepResult`),
  its HTTP app :func:`create_app`, the HTTP :class:`Client` (:class:`StepReply`), and user
  studies :func:`load_study` (:class:`StudySpec`).

Sub-packages by job hold the rest (see ``docs/design.md``): ``problem``, ``learning``,
``beliefs``, ``priors``, ``rewards``, ``exploration``, ``policies``, ``solvers``, ``formats``,
``agent``, ``scenarios``, ``simulation``, ``experiments``, ``config``, ``report``, ``studies``,
``service``, ``http``, ``frontends``, ``recordings``, ``client`` and ``cli``.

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
    from apomdp.client.api import Client, StepReply
    from apomdp.config.spec import ExperimentSpec, load_spec, paper_spec
    from apomdp.errors import ApomdpError, ParseError, ValidationError
    from apomdp.experiments.condition import Condition
    from apomdp.experiments.grid import run_grid
    from apomdp.experiments.ray_runner import RayRunner
    from apomdp.experiments.runner import ConditionResult, LocalRunner, run_condition
    from apomdp.experiments.stored import load_run
    from apomdp.formats.pomdp_file import PomdpFile, read_pomdp, write_pomdp
    from apomdp.http.app import create_app
    from apomdp.learning.counts import TransitionCounts
    from apomdp.learning.factored import FactoredCounts
    from apomdp.learning.learners import Learning
    from apomdp.policies.alpha_vectors import AlphaVectorPolicy
    from apomdp.policies.files import read_policy, write_policy
    from apomdp.priors.mixture import MixturePrior
    from apomdp.priors.pooled import PooledPrior
    from apomdp.priors.population import PopulationPrior, fit_population_prior
    from apomdp.problem.model import TabularPOMDP
    from apomdp.problem.spaces import ActionSpace, StateSpace
    from apomdp.problem.transitions import DenseTransitions, SparseTransitions, TransitionOperator
    from apomdp.problem.values import ValueFunction, ValueTables
    from apomdp.report import build_report
    from apomdp.rewards.state_value import (
        ISVR,
        MSVR,
        SVR,
        FixedReward,
        StateValueFamily,
        StateValueReward,
    )
    from apomdp.scenarios import Scenario, load_scenario
    from apomdp.service.sessions import SessionService
    from apomdp.service.views import StepResult
    from apomdp.simulation.episode import EpisodeBatch, run_episodes
    from apomdp.simulation.pomdp_rollout import evaluate_policy
    from apomdp.solvers.mdp import PolicyIteration, ValueIteration
    from apomdp.solvers.pbvi import PBVISolver
    from apomdp.solvers.qmdp import QMDPSolver
    from apomdp.solvers.sarsop import SARSOPSolver
    from apomdp.studies.spec import StudySpec, load_study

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
    "Client": "apomdp.client.api",
    "Condition": "apomdp.experiments.condition",
    "ConditionResult": "apomdp.experiments.runner",
    "DenseTransitions": "apomdp.problem.transitions",
    "EpisodeBatch": "apomdp.simulation.episode",
    "Every": "apomdp.agent.schedule",
    "ExactObservation": "apomdp.beliefs.updaters",
    "ExperimentSpec": "apomdp.config.spec",
    "FactoredCounts": "apomdp.learning.factored",
    "FixedReward": "apomdp.rewards.state_value",
    "Growing": "apomdp.agent.schedule",
    "ISVR": "apomdp.rewards.state_value",
    "Learning": "apomdp.learning.learners",
    "LocalRunner": "apomdp.experiments.runner",
    "MSVR": "apomdp.rewards.state_value",
    "MixturePrior": "apomdp.priors.mixture",
    "Never": "apomdp.agent.schedule",
    "NoisyObservation": "apomdp.beliefs.updaters",
    "PBVISolver": "apomdp.solvers.pbvi",
    "ParseError": "apomdp.errors",
    "PointBeliefSmoothing": "apomdp.beliefs.bayes",
    "PolicyIteration": "apomdp.solvers.mdp",
    "PomdpFile": "apomdp.formats.pomdp_file",
    "PooledPrior": "apomdp.priors.pooled",
    "PopulationPrior": "apomdp.priors.population",
    "QMDPSolver": "apomdp.solvers.qmdp",
    "RayRunner": "apomdp.experiments.ray_runner",
    "SARSOPSolver": "apomdp.solvers.sarsop",
    "SVR": "apomdp.rewards.state_value",
    "Scenario": "apomdp.scenarios",
    "SessionService": "apomdp.service.sessions",
    "SparseTransitions": "apomdp.problem.transitions",
    "StateSpace": "apomdp.problem.spaces",
    "StateValueFamily": "apomdp.rewards.state_value",
    "StateValueReward": "apomdp.rewards.state_value",
    "StepReply": "apomdp.client.api",
    "StepResult": "apomdp.service.views",
    "StudySpec": "apomdp.studies.spec",
    "TabularPOMDP": "apomdp.problem.model",
    "TransitionCounts": "apomdp.learning.counts",
    "TransitionOperator": "apomdp.problem.transitions",
    "ValidationError": "apomdp.errors",
    "ValueFunction": "apomdp.problem.values",
    "ValueIteration": "apomdp.solvers.mdp",
    "ValueTables": "apomdp.problem.values",
    "build_agent": "apomdp.agent.setup",
    "build_report": "apomdp.report",
    "create_app": "apomdp.http.app",
    "evaluate_policy": "apomdp.simulation.pomdp_rollout",
    "fit_population_prior": "apomdp.priors.population",
    "from_period": "apomdp.agent.schedule",
    "load_run": "apomdp.experiments.stored",
    "load_scenario": "apomdp.scenarios",
    "load_spec": "apomdp.config.spec",
    "load_study": "apomdp.studies.spec",
    "paper_spec": "apomdp.config.spec",
    "read_policy": "apomdp.policies.files",
    "read_pomdp": "apomdp.formats.pomdp_file",
    "run_condition": "apomdp.experiments.runner",
    "run_episodes": "apomdp.simulation.episode",
    "run_grid": "apomdp.experiments.grid",
    "write_policy": "apomdp.policies.files",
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
    "Client",
    "Condition",
    "ConditionResult",
    "DenseTransitions",
    "EpisodeBatch",
    "Every",
    "ExactObservation",
    "ExperimentSpec",
    "FactoredCounts",
    "FixedReward",
    "Growing",
    "Learning",
    "LocalRunner",
    "MixturePrior",
    "Never",
    "NoisyObservation",
    "PBVISolver",
    "ParseError",
    "PointBeliefSmoothing",
    "PolicyIteration",
    "PomdpFile",
    "PooledPrior",
    "PopulationPrior",
    "QMDPSolver",
    "RayRunner",
    "SARSOPSolver",
    "Scenario",
    "SessionService",
    "SparseTransitions",
    "StateSpace",
    "StateValueFamily",
    "StateValueReward",
    "StepReply",
    "StepResult",
    "StudySpec",
    "TabularPOMDP",
    "TransitionCounts",
    "TransitionOperator",
    "ValidationError",
    "ValueFunction",
    "ValueIteration",
    "ValueTables",
    "__version__",
    "build_agent",
    "build_report",
    "create_app",
    "evaluate_policy",
    "fit_population_prior",
    "from_period",
    "load_run",
    "load_scenario",
    "load_spec",
    "load_study",
    "paper_spec",
    "read_policy",
    "read_pomdp",
    "run_condition",
    "run_episodes",
    "run_grid",
    "write_policy",
    "write_pomdp",
]
