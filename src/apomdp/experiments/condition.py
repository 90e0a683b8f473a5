"""An experimental condition: everything that defines one row of the paper's Table 1."""

from __future__ import annotations

from dataclasses import dataclass, field

from apomdp.agent.agent import Planner
from apomdp.agent.schedule import Every, ReplanSchedule
from apomdp.agent.setup import AgentSetup
from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.errors import ValidationError
from apomdp.learning.learners import Learning
from apomdp.priors.population import check_kind
from apomdp.rewards.schemes import RewardFamily
from apomdp.scenarios import Scenario
from apomdp.simulation.episode import scenario_users
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import DeterministicUsers, UserModel
from apomdp.solvers.qmdp import QMDPSolver


@dataclass(frozen=True)
class Condition:
    """One experimental condition (solver, reward, ``t_c``, scenario, sizes, seed).

    Parameters
    ----------
    scenario
        Spaces and value functions.
    reward
        The reward family (SVR / ISVR / MSVR, or an exploration strategy of
        :mod:`apomdp.exploration.strategies`).
    planner
        The solver (default QMDP); :attr:`solver_name` is its name.
    schedule
        Re-plan schedule (default every step).
    trials, iterations
        Trial count and steps per trial (paper: 1000 x 100).
    seed
        Root seed; trial ``i`` uses ``SeedSequence(seed, spawn_key=(i,))``, so the same seed gives
        the same users and value functions in every condition (paired comparisons).
    users
        Simulated-user model (default: the paper's deterministic users; a benchmark MDP
        scenario always uses its own dynamics).
    discount, smoothing
        Model parameters (paper defaults).
    value_period
        The paper's ``t_V(s)``: redraw the random value functions every that many steps
        (0: never).
    observation_accuracy
        Probability that each state variable is observed correctly (1: fully observable).
    learning
        How the agent learns ``T``: the prior pseudo-count (paper: 1e-3), forgetting, a window,
        a factored model (parents default to the scenario's). Default: the paper's flat counts.
    population_prior
        ``"none"`` (the paper: every user learnt from the flat prior), ``"pooled"`` or
        ``"mixture"``: users arrive in waves of ``wave`` trials, and before each wave the new
        users' prior is fit from the finished users' counts
        (:mod:`apomdp.priors.population`, :mod:`apomdp.experiments.waves`).
    wave
        Users per wave (``>= 1``; only with a population prior).
    """

    scenario: Scenario
    reward: RewardFamily
    planner: Planner = field(default_factory=QMDPSolver)
    schedule: ReplanSchedule = field(default_factory=Every)
    trials: int = 1000
    iterations: int = 100
    seed: int = 0
    users: UserModel = field(default_factory=DeterministicUsers)
    discount: float = 0.95
    smoothing: PointBeliefSmoothing = field(default_factory=PointBeliefSmoothing)
    value_period: int = 0
    observation_accuracy: float = 1.0
    learning: Learning = field(default_factory=Learning)
    population_prior: str = "none"
    wave: int = 50

    def __post_init__(self) -> None:
        if self.scenario.is_mdp:
            object.__setattr__(self, "users", scenario_users(self.scenario, self.users))
        if isinstance(self.trials, bool) or self.trials < 1:
            raise ValidationError("trials", f"must be an integer >= 1, got {self.trials}")
        if isinstance(self.iterations, bool) or self.iterations < 1:
            raise ValidationError("iterations", f"must be an integer >= 1, got {self.iterations}")
        if isinstance(self.seed, bool) or self.seed < 0:
            raise ValidationError("seed", f"must be an integer >= 0, got {self.seed}")
        if isinstance(self.value_period, bool) or self.value_period < 0:
            raise ValidationError(
                "value_period", f"must be an integer >= 0, got {self.value_period}"
            )
        check_kind(self.population_prior)
        if isinstance(self.wave, bool) or not isinstance(self.wave, int) or self.wave < 1:
            raise ValidationError("wave", f"must be an integer >= 1, got {self.wave!r}")
        if self.population_prior != "none":
            if self.learning.forgetting != 1.0 or self.learning.window is not None:
                raise ValidationError(
                    "population_prior", "needs a learner without forgetting or a window"
                )
            if self.observation_accuracy < 1.0:
                raise ValidationError(
                    "population_prior", "needs exact observation (observation_accuracy 1)"
                )
        self.setup  # noqa: B018 - validates discount, observation accuracy and the learner

    @property
    def setup(self) -> AgentSetup:
        """The agents' setup (see :func:`~apomdp.simulation.setup.agent_setup`)."""
        return agent_setup(
            self.scenario,
            self.reward,
            self.planner,
            self.schedule,
            self.discount,
            self.learning,
            self.smoothing,
            self.observation_accuracy,
        )

    @property
    def solver_name(self) -> str:
        """The planner's registry name (``"qmdp"``, ``"sarsop"``)."""
        return self.planner.name

    @property
    def prior(self) -> float:
        """The learner's pseudo-count per cell."""
        return self.learning.prior

    @property
    def waves(self) -> bool:
        """Whether users arrive in waves with a population prior."""
        return self.population_prior != "none"

    @property
    def label(self) -> str:
        """E.g. ``"reduced QMDP ISVR t_c=every 1"``."""
        text = (
            f"{self.scenario.name} {self.solver_name.upper()} {self.reward.name.upper()} "
            f"t_c={self.schedule.describe()}"
        )
        return f"{text} prior={self.population_prior}" if self.waves else text
