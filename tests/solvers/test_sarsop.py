import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import read_pomdp
from apomdp.problem.model import TabularPOMDP, identity_observations
from apomdp.problem.transitions import DenseTransitions
from apomdp.solvers.mdp import PolicyIteration
from apomdp.solvers.pbvi import PBVISolver
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver, _cache, backup, bounds, prune, sample, tree
from tests.models import tiger
from tests.paths import BENCHMARKS

BENCH = BENCHMARKS
REFS = json.loads((BENCH / "references.json").read_text()) if BENCH.exists() else {}


# ---------------------------------------------------------------- exact 2-state values
def _envelope(vecs: np.ndarray) -> np.ndarray:
    """Upper envelope on [0, 1] of lines v(p) = a0 (1 - p) + a1 p (exact pruning in 1-D)."""
    slope = vecs[:, 1] - vecs[:, 0]
    order = np.lexsort((vecs[:, 0], slope))
    hull: list[np.ndarray] = []
    for v in vecs[order]:
        if hull and abs((hull[-1][1] - hull[-1][0]) - (v[1] - v[0])) < 1e-12:
            hull.pop()  # same slope, v has the larger intercept (sorted)
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            # b is useless if v overtakes a no later than b does
            x_ab = (a[0] - b[0]) / ((b[1] - b[0]) - (a[1] - a[0]))
            x_av = (a[0] - v[0]) / ((v[1] - v[0]) - (a[1] - a[0]))
            if x_av <= x_ab:
                hull.pop()
            else:
                break
        hull.append(v)
    lines = np.array(hull)
    # line k is the maximum on [x_{k-1}, x_k]; keep those meeting [0, 1]
    keep = []
    for k in range(len(lines)):
        lo = -np.inf if k == 0 else _cross(lines[k - 1], lines[k])
        hi = np.inf if k == len(lines) - 1 else _cross(lines[k], lines[k + 1])
        if hi >= 0.0 and lo <= 1.0 and hi > lo:
            keep.append(k)
    return lines[keep]


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - b[0]) / ((b[1] - b[0]) - (a[1] - a[0])))


def exact_value_2states(m: TabularPOMDP, horizon: int) -> np.ndarray:
    """Exact finite-horizon value vectors of a 2-state POMDP (Monahan's backup, exact pruning)."""
    g = m.discount
    gamma_set = np.zeros((1, 2))
    for _ in range(horizon):
        candidates = []
        for a in range(m.n_actions):
            acc = m.rewards[:, a][None, :]
            for o in range(m.n_observations):
                proj = (m.transitions[a] * m.Z[a][:, o][None, :]) @ gamma_set.T  # (2, K)
                proj = g * proj.T  # (K, 2)
                acc = _envelope((acc[:, None, :] + proj[None, :, :]).reshape(-1, 2))
            candidates.append(acc)
        gamma_set = _envelope(np.concatenate(candidates))
    return gamma_set


def random_pomdp(seed: int, n_a: int = 2, n_o: int = 2, gamma: float = 0.8) -> TabularPOMDP:
    """Tiger-like random POMDPs: a costly informative action and risky state-dependent ones."""
    rng = np.random.default_rng(seed)
    t = rng.dirichlet(np.ones(2), size=(n_a, 2))
    t[0] = np.eye(2) * 0.9 + 0.05
    z = rng.dirichlet(np.ones(n_o) * 0.7, size=(n_a, 2))
    r = rng.normal(size=(2, n_a)) * 5
    r[:, 0] = -1.0
    r[:, 1:] = np.where(rng.random((2, n_a - 1)) < 0.5, 10.0, -20.0) * rng.random((2, n_a - 1))
    b0 = rng.dirichlet(np.ones(2))
    return TabularPOMDP(t, r, z, gamma, b0)


def tail(m: TabularPOMDP, horizon: int) -> float:
    """Bound on |V* - V_H| for the H-step value with zero terminal value."""
    return float(m.discount**horizon * np.abs(m.rewards).max() / (1 - m.discount))


# (actions, observations, seed): random problems whose exact value functions have 1 to ~260
# vectors at horizon 20 (found by a scan; the exact computation explodes on some others)
EXACT_CASES = [(2, 2, 0), (2, 2, 3), (2, 2, 5), (2, 2, 7), (3, 2, 0), (3, 2, 3), (2, 3, 0)]


@pytest.mark.parametrize(("n_a", "n_o", "seed"), EXACT_CASES)
def test_bounds_bracket_the_exact_value(n_a, n_o, seed):
    m = random_pomdp(seed, n_a, n_o, gamma=0.5)
    h = 20
    exact = float((exact_value_2states(m, h) @ m.b0).max())
    eps = tail(m, h)
    res = SARSOPSolver(precision=1e-4, timeout=20).solve(m)
    assert res.lower <= exact + eps + 1e-9
    assert res.upper >= exact - eps - 1e-9
    assert res.converged and res.gap <= 1e-4
    qmdp = float(QMDPSolver().solve(m).policy.value(m.b0))
    assert res.lower <= qmdp + 1e-9  # QMDP is an upper bound on the optimum


def test_tiger_value_and_policy():
    res = SARSOPSolver(precision=1e-3).solve(tiger())
    assert res.converged
    assert 19.36 <= res.lower <= 19.3714 <= res.upper <= 19.38
    assert int(res.policy.action([0.5, 0.5])) == 0  # listen when unsure
    assert int(res.policy.action([0.97, 0.03])) == 2  # open the right door
    assert res.history[0].upper > res.history[-1].upper  # diagnostics as data
    assert res.history[-1].alpha_vectors == res.policy.n_vectors


def test_time_and_iteration_limits_and_validation():
    m = read_pomdp(BENCH / "Hallway.pomdp").model if BENCH.exists() else tiger()
    # a gap below float resolution, no stall rule: only the time limit can stop it
    res = SARSOPSolver(precision=1e-13, timeout=0.5, stall_iterations=None).solve(m)
    assert not res.converged and res.stopped == "timeout" and res.seconds < 2.0
    capped = SARSOPSolver(precision=1e-9, max_iterations=3).solve(tiger())
    assert capped.iterations == 3
    with pytest.raises(ValidationError, match="discount"):
        SARSOPSolver().solve(TabularPOMDP(np.ones((1, 1, 1)), np.zeros((1, 1)), discount=1.0))
    with pytest.raises(ValidationError, match="precision"):
        SARSOPSolver(precision=0)


def test_fully_observable_model_equals_the_mdp():
    rng = np.random.default_rng(4)
    n_s, n_a = 9, 3
    t = rng.dirichlet(np.ones(n_s) * 0.3, size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a))
    m = TabularPOMDP(t, r, identity_observations(n_s, n_a), 0.95)
    res = SARSOPSolver().solve(m)
    q = QMDPSolver().solve(m).policy.alphas  # (A, S) = Q^T
    # value at b0: max_a b0 . Q[:, a] (the first action is chosen before seeing the state)
    assert res.lower == pytest.approx(float((q @ m.b0).max()), abs=1e-6)
    assert res.converged
    for s in range(n_s):
        assert int(res.policy.action(np.eye(n_s)[s])) == int(q[:, s].argmax())


def test_warm_start_keeps_bounds_valid():
    m = read_pomdp(BENCH / "4x3.95.POMDP").model if BENCH.exists() else tiger()
    solver = SARSOPSolver(precision=1e-2)
    cold = solver.solve(m)
    # a nearby model (rewards scaled up, so the old upper bound is no longer valid as is)
    m2 = m.with_rewards(m.rewards * 1.01 + 0.01)
    warm = solver.solve(m2, previous=cold)
    cold2 = solver.solve(m2)
    assert warm.converged and cold2.converged
    assert warm.lower <= cold2.upper + 1e-9 and warm.upper >= cold2.lower - 1e-9
    assert np.all(warm.fib >= cold2.fib - 1e-9)  # the revalidated bound is still an upper bound


def test_pbvi_baseline_shares_the_backups():
    res = PBVISolver(precision=1e-2, timeout=2).solve(tiger())
    assert res.lower == pytest.approx(19.37, abs=0.05)
    assert res.lower <= 19.3714


# ---------------------------------------------------------------------- stop rules
# Tiger (gamma 0.95): SARSOP brackets it in [19.37136837489, 19.37136837502]
TIGER_OPTIMUM = 19.3713683749


def test_pbvi_stops_by_itself_when_its_bounds_stall():
    # PBVI's upper bound on Tiger freezes ~1.5 above the optimum: without a stall rule and a
    # time limit it never returns
    res = PBVISolver().solve(tiger())
    assert res.stopped == "stalled" and not res.converged
    assert res.seconds < 5.0
    assert res.lower <= TIGER_OPTIMUM <= res.upper
    assert res.upper - res.lower > 1.0
    # the rule counts rounds: the same run stops at the same round
    assert PBVISolver().solve(tiger()).iterations == res.iterations


def test_sarsop_stalls_below_its_floating_point_resolution():
    # no float gap closes to 1e-13 on values ~19: the gap stops shrinking and the solve stops
    res = SARSOPSolver(precision=1e-13).solve(tiger())
    assert res.stopped == "stalled" and not res.converged
    assert res.lower <= TIGER_OPTIMUM + 1e-6 and res.upper >= TIGER_OPTIMUM - 1e-6
    assert res.lower <= res.upper and res.gap < 1e-8
    last = res.history[-1]
    assert last.iterations == res.iterations
    # deterministic: stalled after the same trial, 1000 (the default) trials after the last
    # progress
    again = SARSOPSolver(precision=1e-13).solve(tiger())
    assert (again.iterations, again.lower, again.upper) == (res.iterations, res.lower, res.upper)
    shorter = SARSOPSolver(precision=1e-13, stall_iterations=100).solve(tiger())
    assert shorter.stopped == "stalled"
    assert shorter.iterations == res.iterations - 900
    assert SARSOPSolver(precision=1e-9).solve(tiger()).stopped == "converged"


def test_every_stop_reason():
    m = tiger()
    assert SARSOPSolver().solve(m).stopped == "converged"
    capped = SARSOPSolver(precision=1e-13, max_iterations=3).solve(m)
    assert (capped.stopped, capped.iterations, capped.converged) == ("max_iterations", 3, False)
    timed = SARSOPSolver(precision=1e-13, timeout=1e-3).solve(m)
    assert timed.stopped == "timeout" and not timed.converged
    vec = SARSOPSolver(precision=1e-13, max_alpha_vectors=3).solve(m)
    assert vec.stopped == "max_alpha_vectors"
    pbvi = PBVISolver(timeout=1e-3).solve(m)
    assert pbvi.stopped == "timeout"
    with pytest.raises(ValidationError, match="stall_iterations"):
        SARSOPSolver(stall_iterations=0)
    with pytest.raises(ValidationError, match="stall_tolerance"):
        PBVISolver(stall_tolerance=1.0)


def test_stall_rule_can_be_switched_off():
    res = SARSOPSolver(precision=1e-13, stall_iterations=None, max_iterations=3000).solve(tiger())
    assert res.stopped == "max_iterations" and res.iterations == 3000


def test_kernel_caches_are_keyed_on_the_whole_package():
    # a cached kernel holds the kernels it calls from other modules: its cache must be
    # invalidated when any module of the package changes, not only its own
    kernels = [
        f
        for mod in (backup, bounds, prune, sample, tree)
        for f in vars(mod).values()
        if hasattr(f, "py_func") and f.py_func.__module__ == mod.__name__
    ]
    assert len(kernels) > 20
    for f in kernels:
        locator = f._cache._impl.locator
        assert type(locator).__name__.startswith("SARSOP"), f
        assert locator.get_source_stamp() == _cache.package_stamp()
        assert Path(locator.get_cache_path()).name == _cache.stamp_directory()


_STALE_INDEX = r"""
import pickle
from pathlib import Path
import numba
import numpy as np
from apomdp.solvers.sarsop import _cache, tree

# ("another stamp", {<a class this version lacks>: None}), pickled by hand (protocol 0)
STALE = b"(Vanother stamp\n}(capomdp.solvers.sarsop.state\nRemovedInAnotherVersion\nNut."
kernel = tree.belief_hash._cache._cache_file
here = Path(kernel._index_path)
assert here.parent.name == _cache.stamp_directory()
stale = [here.parent.parent / here.name, here.parent.parent / "apomdp-0000000000000000" / here.name]
for path in stale:  # another version's index: numba's header, then a type this one lacks
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        pickle.dump(numba.__version__, f)
        f.write(STALE)
h = tree.belief_hash(np.array([0.25, 0.75]))
print(h, here.exists(), all(p.read_bytes().endswith(STALE) for p in stale))
"""


def test_another_versions_cache_index_is_never_read(tmp_path):
    # an upgrade leaves the old version's numba index files behind; numba unpickles an index
    # (types included) before comparing stamps, so reading one that names a class this
    # version lacks would raise. Each stamp has its own directory: the kernel compiles and
    # caches in its own, and the stale indexes are left untouched.
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", _STALE_INDEX], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    h, cached, untouched = out.stdout.split()
    assert int(h) == int(tree.belief_hash(np.array([0.25, 0.75])))
    assert cached == "True" and untouched == "True"


# ------------------------------------------------------------- benchmark references
SOLVED = [k for k, v in REFS.items() if v.get("gap_1e-3_reached")]
UNSOLVED = [k for k, v in REFS.items() if "final" in v and not v.get("gap_1e-3_reached")]
SLOW_SOLVED = {"4x3.95.POMDP", "4x5x2.95.POMDP"}


def _check_bracket(name: str, lower: float, upper: float) -> None:
    ref = REFS[name]["final"]
    assert lower <= ref["upper"] + 1e-3, (lower, ref)
    assert upper >= ref["lower"] - 1e-3, (upper, ref)


@pytest.mark.skipif(not BENCH.exists(), reason="benchmark problems not available")
@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_SOLVED else n for n in SOLVED],
)
def test_problems_the_reference_solved_are_solved(name):
    model = read_pomdp(BENCH / name).model
    res = SARSOPSolver(precision=1e-3, timeout=60).solve(model)
    assert res.converged, (res.lower, res.upper, res.seconds)
    _check_bracket(name, res.lower, res.upper)


@pytest.mark.skipif(not BENCH.exists(), reason="benchmark problems not available")
@pytest.mark.parametrize("name", UNSOLVED)
def test_bounds_overlap_the_reference_on_hard_problems(name):
    model = read_pomdp(BENCH / name).model
    res = SARSOPSolver(precision=1e-3, timeout=3).solve(model)
    _check_bracket(name, res.lower, res.upper)
    assert res.lower <= float(QMDPSolver().solve(model).policy.value(model.b0)) + 1e-9


@pytest.mark.skipif(not BENCH.exists(), reason="benchmark problems not available")
def test_aloha_passes_the_references_10s_lower_bound_in_20_trials():
    # gamma = 0.999: a trial is ~690 steps deep round a few beliefs. Backing up each node on the
    # way down as well as on the way back (as APPL does) lifts the lower bound past APPL's
    # 10-second one (534.785) in 20 trials; backing up only on the way back, 60 trials reached
    # 533.81. Trials are counted, so this does not depend on the machine's speed.
    model = read_pomdp(BENCH / "aloha.10.POMDP").model
    res = SARSOPSolver(max_iterations=20, stall_iterations=None).solve(model)
    assert res.iterations == 20
    assert res.lower >= REFS["aloha.10.POMDP"]["at_10s"]["lower"]
    _check_bracket("aloha.10.POMDP", res.lower, res.upper)


@pytest.mark.skipif(not BENCH.exists(), reason="benchmark problems not available")
def test_renormalised_4x4_matches_the_reference():
    model = read_pomdp(BENCH / "4x4.95.POMDP").model
    res = SARSOPSolver(precision=1e-3, timeout=60).solve(model)
    ref = REFS["4x4.95.POMDP"]["renormalised"]
    assert res.converged
    assert res.lower <= ref["upper"] + 1e-3 and res.upper >= ref["lower"] - 1e-3


def test_plan_info_reports_each_solve():
    m = tiger()
    op, r = m.operator, m.rewards
    solver = SARSOPSolver()
    # fully observable: the exact MDP shortcut, bounds equal at the uniform root belief
    full = solver.plan(op, r, m.discount).info()
    q = QMDPSolver(PolicyIteration()).solve(m).mdp.q
    assert full["exact_mdp"] is True and full["stopped"] == "converged"
    assert full["lower"] == full["upper"] == pytest.approx(float((0.5 * q.sum(axis=0)).max()))
    # with Tiger's sensor: one SARSOP solve, reported as SARSOPResult.info
    z = m.observations
    plan = solver.plan(op, r, m.discount, observations=z, belief=m.b0)
    info = plan.info()
    res = plan.results[0]
    assert info["exact_mdp"] is False and info["stopped"] == "converged"
    assert (info["lower"], info["upper"], info["iterations"]) == (
        res.lower,
        res.upper,
        res.iterations,
    )
    assert info["lower"] <= TIGER_OPTIMUM <= info["upper"] and info["gap"] <= 1e-3
    # a batch of two models: one value per model, their seconds summed
    batch = DenseTransitions(np.stack([m.transitions, m.transitions]))
    two_plan = solver.plan(batch, np.stack([r, r]), m.discount, observations=z)
    two = two_plan.info()
    assert two["stopped"] == ["converged", "converged"] and len(two["lower"]) == 2
    # (the same model twice: each solve stops within 1e-3 of the optimum)
    assert two["lower"] == [pytest.approx(TIGER_OPTIMUM, abs=1e-3)] * 2
    assert all(lo <= TIGER_OPTIMUM <= up for lo, up in zip(two["lower"], two["upper"], strict=True))
    assert two["seconds"] == sum(p.seconds for p in two_plan.results)


def test_a_kernel_being_compiled_is_announced_and_a_loaded_one_is_not(monkeypatch):
    import numba as nb

    from apomdp.solvers.sarsop import _compiling, solver

    @nb.njit
    def fresh(x):  # never compiled yet: announced as it compiles
        return x + 1

    said: list[str] = []
    with _compiling.announce_compiles(said.append, package=__name__):
        fresh(1)
        fresh(2)  # compiled already: nothing more said
    assert said[0] == _compiling.COMPILE_NOTICE
    assert said[1].startswith("compiling kernel 1: test_sarsop.fresh (")
    assert said[2].startswith("compiled 1 kernel(s) in ")
    assert len(said) == 3
    said.clear()
    with _compiling.announce_compiles(said.append, package=__name__):
        fresh(3)
    assert said == []  # ready: nothing to do, nothing said
    # the solvers' kernels, once compiled (or loaded from the cache): nothing said
    solver.compile_kernels()
    solver.compile_kernels(solver="pbvi")
    monkeypatch.setattr(solver, "_ready", set())
    solver.compile_kernels(said.append)
    solver.compile_kernels(said.append, solver="pbvi")
    assert said == [] and solver._ready == {"sarsop", "pbvi"}
    with pytest.raises(ValidationError, match="solver"):
        solver.compile_kernels(solver="qmdp")


def test_the_warmup_compiles_each_kernel_for_the_types_a_solve_passes():
    # in a fresh process: warm up, solve, and no kernel has a second compiled version
    code = """
import numba as nb
from apomdp.solvers.pbvi import PBVISolver
from apomdp.solvers.sarsop import SARSOPSolver, _warmup, compile_kernels, tree
from tests.models import tiger

m = tiger()
compile_kernels()
compile_kernels(solver="pbvi")
SARSOPSolver(max_iterations=50).solve(m)
SARSOPSolver(max_iterations=5).solve(m, previous=SARSOPSolver(max_iterations=5).solve(m))
PBVISolver(max_beliefs=8).solve(m)
for name, (dispatcher, args) in _warmup.kernel_calls(tree.Workspace(m)).items():
    assert dispatcher.signatures == [tuple(nb.typeof(a) for a in args)], name
"""
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[2])
    from apomdp.solvers.sarsop import _warmup

    assert "run_trials" not in _warmup.KERNELS["pbvi"]


def test_a_backup_keeps_its_vector_only_for_a_gain_above_its_share_of_the_gap():
    # Tiger with its blind vectors only (all worth -20 at these beliefs): one backup near a
    # corner raises the bound there by about 10 (open the door). With a gain share far above
    # that, a detached node's vector is dropped but the node's own bound still takes
    # the backed-up value (a valid bound either way); the root keeps any gain, so the
    # vectors' value at the root is the bound reported there.
    from apomdp.solvers.sarsop.backup import backup_node
    from apomdp.solvers.sarsop.bounds import blind_policy_vectors, lower_value
    from apomdp.solvers.sarsop.state import N_VECTORS

    for share, kept_detached in ((0.0, True), (1e6, False)):
        ws = tree.Workspace(tiger(), gain_share=share)
        for a, alpha in enumerate(blind_policy_vectors(ws.model)):
            ws.add_vector(alpha, a)
        ws.upper.corner[:] = 100.0
        root = ws.add_node(np.array([0.97, 0.03]), 0)
        other = ws.add_node(np.array([0.99, 0.01]), 0)
        k0 = int(ws.cnt[N_VECTORS])
        assert lower_value(ws.nodes.B[other], ws.lower.G, k0) == pytest.approx(-20.0)
        backup_node(ws, other)
        assert int(ws.cnt[N_VECTORS]) == k0 + int(kept_detached)
        # rose either way: open the tiger-free door, 0.99 * 10 + 0.01 * (-100) = 8.9, then
        # the blind -20: 8.9 + 0.95 * (-20) = -10.1
        assert ws.nodes.lb[other] == pytest.approx(-10.1, abs=1e-9)
        vectors_there = lower_value(ws.nodes.B[other], ws.lower.G, int(ws.cnt[N_VECTORS]))
        assert (vectors_there == pytest.approx(ws.nodes.lb[other])) == kept_detached
        backup_node(ws, root)
        k = int(ws.cnt[N_VECTORS])
        assert lower_value(ws.nodes.B[root], ws.lower.G, k) == pytest.approx(ws.nodes.lb[root])
        assert ws.nodes.lb[root] > -13.0


def test_a_hard_time_limit_stops_sarsop_and_changes_nothing_within_it():
    m = read_pomdp(BENCH / "Hallway.pomdp").model if BENCH.exists() else tiger()
    # nothing else can stop this solve (no timeout, a gap below float resolution, no stall rule)
    res = SARSOPSolver(precision=1e-13, stall_iterations=None, time_limit=0.5).solve(m)
    assert res.stopped == "timeout" and not res.converged and 0.5 <= res.seconds < 2.5
    # a solve that ends within the limit is the same as without it (the FIB's share untouched)
    free = SARSOPSolver(precision=1e-3).solve(tiger())
    limited = SARSOPSolver(precision=1e-3, time_limit=3600.0).solve(tiger())
    assert (free.lower, free.upper, free.iterations) == (
        limited.lower, limited.upper, limited.iterations)  # fmt: skip
    np.testing.assert_array_equal(free.policy.alphas, limited.policy.alphas)
    with pytest.raises(ValidationError, match=r"^time_limit: must be > 0 seconds"):
        SARSOPSolver(time_limit=0.0)


def test_the_fully_observable_shortcut_obeys_the_time_limit():
    rng = np.random.default_rng(2)
    n_s, n_a = 40, 3
    t = rng.dirichlet(np.ones(n_s), size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a))
    op = DenseTransitions(t)
    plan = SARSOPSolver(time_limit=1e-9).plan(op, r, 0.95)  # past before the first check
    assert plan.info()["stopped"] == "timeout" and plan.info()["exact_mdp"]
    free = SARSOPSolver().plan(op, r, 0.95)
    assert free.info()["stopped"] == "converged"


def test_a_fully_observed_plan_above_the_exact_limit_runs_value_iteration_on_the_counts(
    monkeypatch,
):
    """Above EXACT_MDP_MAX_STATES states the observed plan is value iteration on the learned
    model (no dense A x S x S, no belief tree), its bounds within precision of the exact MDP's
    value and bracketing it."""
    from apomdp.learning.counts import TransitionCounts
    from apomdp.solvers.sarsop.bounds import EXACT_MDP_MAX_STATES

    n_s, n_a, gamma = EXACT_MDP_MAX_STATES + 44, 3, 0.95
    rng = np.random.default_rng(7)
    counts = TransitionCounts(n_s, n_a, prior=0.01)
    counts.record(
        rng.integers(0, n_s, 20_000), rng.integers(0, n_a, 20_000), rng.integers(0, 40, 20_000)
    )
    r = rng.normal(size=(n_s, n_a))
    exact = PolicyIteration().solve(DenseTransitions(counts.dense()), r, gamma)
    b0 = np.full(n_s, 1.0 / n_s)
    v_star = float((np.asarray(exact.q) * b0[:, None]).sum(axis=0).max())

    def no_dense(self):
        raise AssertionError("the plan formed the dense transitions")

    monkeypatch.setattr(TransitionCounts, "dense", no_dense)
    monkeypatch.setattr(TransitionCounts, "probabilities", no_dense)
    solver = SARSOPSolver(precision=1e-3)
    plan = solver.plan(counts, r, gamma)
    info = plan.info()
    assert info["exact_mdp"] and info["mdp_solver"] == "value_iteration"
    assert info["stopped"] == "converged"
    assert 0 < info["upper"] - info["lower"] <= 1e-3
    assert info["lower"] - 1e-12 <= v_star <= info["upper"] + 1e-12
    np.testing.assert_allclose(plan.policy.alphas, np.asarray(exact.q).T, atol=1e-3)
    # warm-started from itself: a few sweeps, the same bounds
    again = solver.plan(counts, r, gamma, previous=plan)
    assert int(np.max(again.mdp.iterations)) < int(np.max(plan.mdp.iterations)) // 10
    assert again.info()["lower"] - 1e-12 <= v_star <= again.info()["upper"] + 1e-12
    # the memory the service reserves for it: S x A arrays, not A x S x S
    assert solver.memory_bytes(n_s, n_a, None, 1) <= 8 * n_s * n_a * 8  # 8 arrays of S x A
    with pytest.raises(ValidationError, match=r"^discount: is 1.0"):
        solver.plan(counts, r, 1.0)
