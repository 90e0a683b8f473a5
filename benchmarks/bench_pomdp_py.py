"""apomdp's POMCP beside pomdp-py's, same problems, same machine, same run (issue 29, item 7).

pomdp-py is not a dependency of apomdp: this script runs in the benchmark's own environment::

    python -m venv .venv-bench
    .venv-bench/bin/pip install pomdp-py==1.3.5.1 -e .
    .venv-bench/bin/python benchmarks/bench_pomdp_py.py [--quick]

Both planners search the same tabular models (Tiger and RockSample(5,5) from the benchmark
folder; Tag and RockSample(7,8) written by :mod:`apomdp.formats.standard_problems`), with random
rollouts, the same exploration constant (the range of the rewards), the same depth and the
same discount. pomdp-py's models are thin Python classes over apomdp's sparse rows (each
``sample`` draws one successor by a binary search in the row). For each problem and budget the
script prints simulations per second of both, and the mean discounted return with its 95 %
CI over ``--episodes`` episodes at equal simulations per decision and at equal wall time per
decision (apomdp given pomdp-py's measured time); an episode of pomdp-py whose belief runs
out of particles is counted (and its return kept up to that point).
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import io
import itertools
import math
import os
import platform
import random
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pomdp_py

from apomdp.cli.blas import limit_blas_threads
from apomdp.formats import read_pomdp, write_rocksample, write_tag
from apomdp.problem.generative import TabularGenerative
from apomdp.simulation.online_rollout import terminal_states
from apomdp.solvers.pomcp import POMCP, BeliefDepletedError
from problems import BENCH, references


def _indexed(base: type, name: str) -> Any:
    """A class of ``base`` (a pomdp-py State, Action or Observation) holding an index ``i``.
    (pomdp-py's Cython bases do not take a shared Python mixin: deepcopy then fails.)"""

    def __init__(self: Any, i: int) -> None:
        self.i = int(i)

    def __eq__(self: Any, other: object) -> bool:
        return type(other) is type(self) and other.i == self.i  # type: ignore[attr-defined]

    return type(name, (base,), {
        "__init__": __init__, "__eq__": __eq__, "__hash__": lambda self: self.i,
        "__deepcopy__": lambda self, memo: self,  # immutable
    })  # fmt: skip


Id = _indexed(pomdp_py.State, "Id")
Act = _indexed(pomdp_py.Action, "Act")
Obs = _indexed(pomdp_py.Observation, "Obs")


def _rows(ptr: np.ndarray, idx: np.ndarray, cum: np.ndarray) -> list[tuple[list[float], list[int]]]:
    """Each row's cumulative probabilities and successors as Python lists (for ``bisect``:
    a draw costs pomdp-py's models no NumPy call)."""
    return [(cum[lo:hi].tolist(), idx[lo:hi].tolist()) for lo, hi in itertools.pairwise(ptr)]


def _draw(row: tuple[list[float], list[int]]) -> int:
    cum, succ = row
    return succ[min(bisect.bisect_right(cum, random.random()), len(succ) - 1)]


class Transition(pomdp_py.TransitionModel):  # type: ignore[misc]
    def __init__(self, g: TabularGenerative, states: list[Any]) -> None:
        self.rows = _rows(g.t_indptr, g.t_states, g.t_cumulative)
        self.states, self.n = states, g.n_states

    def sample(self, state: Any, action: Any) -> Any:
        return self.states[_draw(self.rows[action.i * self.n + state.i])]


class Observation(pomdp_py.ObservationModel):  # type: ignore[misc]
    def __init__(self, g: TabularGenerative, obs: list[Any]) -> None:
        self.rows = _rows(g.z_indptr, g.z_obs, g.z_cumulative)
        self.obs, self.n = obs, g.n_states

    def sample(self, next_state: Any, action: Any) -> Any:
        return self.obs[_draw(self.rows[action.i * self.n + next_state.i])]


class Reward(pomdp_py.RewardModel):  # type: ignore[misc]
    def __init__(self, g: TabularGenerative) -> None:
        self.r = g.rewards.tolist()

    def sample(self, state: Id, action: Id, next_state: Id) -> float:
        return float(self.r[state.i][action.i])


class Policy(pomdp_py.RolloutPolicy):  # type: ignore[misc]
    def __init__(self, actions: list[Any]) -> None:
        self.actions = actions

    def sample(self, state: Id) -> Id:
        return random.choice(self.actions)

    def rollout(self, state: Id, history: Any = None) -> Id:
        return random.choice(self.actions)

    def get_all_actions(self, state: Any = None, history: Any = None) -> list[Any]:
        return self.actions


def pomdp_py_agent(g: TabularGenerative, particles: int, rng: np.random.Generator) -> Any:
    states = [Id(s) for s in range(g.n_states)]
    actions = [Act(a) for a in range(g.n_actions)]
    obs = [Obs(o) for o in range(g.n_observations)]
    init = [states[int(s)] for s in g.sample_initial_many(particles, rng)]
    policy = Policy(actions)
    agent = pomdp_py.Agent(
        pomdp_py.Particles(init), policy, Transition(g, states), Observation(g, obs), Reward(g)
    )
    return agent, states, obs


def run_pomdp_py(g: TabularGenerative, sims: int, c: float, depth: int, episodes: int,
                 seed: int) -> dict[str, float]:  # fmt: skip
    """pomdp-py's POMCP: seconds per decision, returns, episodes whose particles ran out."""
    with contextlib.redirect_stdout(io.StringIO()):  # its "Particle reinvigoration" lines
        return _run_pomdp_py(g, sims, c, depth, episodes, seed)


def _run_pomdp_py(g: TabularGenerative, sims: int, c: float, depth: int, episodes: int,
                  seed: int) -> dict[str, float]:  # fmt: skip
    random.seed(seed)
    env = np.random.default_rng(seed + 1)
    done = terminal_states(g)
    returns, plan_time, decisions, deprived = [], 0.0, 0, 0
    for _ in range(episodes):
        agent, _, obs = pomdp_py_agent(g, 1000, env)
        planner = pomdp_py.POMCP(
            max_depth=depth,
            discount_factor=g.discount,
            num_sims=sims,
            exploration_const=c,
            rollout_policy=agent.policy_model,
        )
        s = g.sample_initial(env)
        total, weight = 0.0, 1.0
        for _ in range(depth):
            t0 = time.perf_counter()
            try:
                action = planner.plan(agent)
            except Exception:  # an empty belief: pomdp-py cannot sample a particle
                deprived += 1
                break
            plan_time += time.perf_counter() - t0
            decisions += 1
            s, o, r = g.step(s, action.i, env)
            total += weight * r
            weight *= g.discount
            if done[s]:
                break
            try:
                planner.update(agent, action, obs[o])
            except Exception:
                deprived += 1
                break
        returns.append(total)
    arr = np.asarray(returns)
    return {
        "per_decision": plan_time / max(decisions, 1),
        "mean": float(arr.mean()),
        "ci95": float(1.96 * arr.std(ddof=1) / math.sqrt(arr.size)),
        "deprived": deprived,
    }


def run_apomdp(g: TabularGenerative, sims: int | None, seconds: float | None, c: float,
               depth: int, episodes: int, seed: int) -> dict[str, float]:  # fmt: skip
    """apomdp's POMCP on the same model, the same episode loop."""
    planner = POMCP(g, c=c, simulations=sims, seconds=seconds, max_depth=depth, seed=seed)
    env = np.random.default_rng(seed + 1)
    done = terminal_states(g)
    returns, plan_time, decisions, total_sims, deprived = [], 0.0, 0, 0, 0
    for _ in range(episodes):
        planner.reset()
        s = g.sample_initial(env)
        total, weight = 0.0, 1.0
        for _ in range(depth):
            d = planner.plan()
            plan_time += d.seconds
            total_sims += d.simulations
            decisions += 1
            s, o, r = g.step(s, d.action, env)
            total += weight * r
            weight *= g.discount
            if done[s]:
                break
            try:
                planner.update(d.action, o)
            except BeliefDepletedError:
                deprived += 1
                break
        returns.append(total)
    arr = np.asarray(returns)
    return {"per_decision": plan_time / max(decisions, 1), "mean": float(arr.mean()),
            "ci95": float(1.96 * arr.std(ddof=1) / math.sqrt(arr.size)),
            "sims_per_s": total_sims / plan_time, "deprived": deprived}  # fmt: skip


def problems(tmp: Path, big: bool) -> list[tuple[str, Path]]:
    out = [("Tiger", BENCH / "Tiger.pomdp"), ("RockSample(5,5)", BENCH / "RockSample_5_5.pomdp")]
    out.append(("Tag", write_tag(tmp / "Tag.pomdp")))
    if big:
        out.append(("RockSample(7,8)", write_rocksample(tmp / "RockSample_7_8.pomdp", 7, 8)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--depth", type=int, default=20, help="search depth and episode length")
    ap.add_argument("--budgets", type=int, nargs="+", default=[100, 1000, 10_000])
    ap.add_argument("--quick", action="store_true", help="20 episodes, budgets 100 and 1,000")
    ap.add_argument("--no-big", action="store_true", help="leave RockSample(7,8) out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    limit_blas_threads()
    episodes = 20 if args.quick else args.episodes
    budgets = [100, 1000] if args.quick else args.budgets
    refs = references()
    version = getattr(pomdp_py, "__version__", "1.3.5.1")
    print(
        f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python "
        f"{platform.python_version()}, pomdp-py {version}; {episodes} episodes of at most "
        f"{args.depth} steps, search depth {args.depth}, random rollouts"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in problems(Path(tmp), not args.no_big):
            g = TabularGenerative.from_model(read_pomdp(path).model)
            c = float(g.rewards.max() - g.rewards.min())
            ref = refs.get(path.name, {}).get("final")
            sarsop = f"; APPL SARSOP [{ref['lower']:.2f}, {ref['upper']:.2f}]" if ref else ""
            print(f"\n{name}: {g.n_states} states, {g.n_actions} actions, "
                  f"{g.n_observations} observations, c = {c:g}{sarsop}")  # fmt: skip
            for sims in budgets:
                theirs = run_pomdp_py(g, sims, c, args.depth, episodes, args.seed)
                ours = run_apomdp(g, sims, None, c, args.depth, episodes, args.seed)
                timed = run_apomdp(g, None, theirs["per_decision"], c, args.depth, episodes,
                                   args.seed)  # fmt: skip
                print(
                    f"  {sims:>6,} sims: pomdp-py {theirs['per_decision'] * 1e3:8.2f} ms/decision"
                    f" ({sims / theirs['per_decision']:>9,.0f} sims/s), return "
                    f"{theirs['mean']:7.2f} ± {theirs['ci95']:.2f}, particles ran out in "
                    f"{theirs['deprived']} episodes"
                )
                print(
                    f"          apomdp   {ours['per_decision'] * 1e3:8.2f} ms/decision "
                    f"({ours['sims_per_s']:>9,.0f} sims/s, "
                    f"{ours['sims_per_s'] * theirs['per_decision'] / sims:.0f}x), return "
                    f"{ours['mean']:7.2f} ± {ours['ci95']:.2f} ({ours['deprived']} deprived); at "
                    f"pomdp-py's time per decision {timed['mean']:7.2f} ± {timed['ci95']:.2f}"
                )


if __name__ == "__main__":
    main()
