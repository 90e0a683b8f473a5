"""Specs and the registry beyond the paper: strategy knobs, the oracle, users and learning."""

import pytest

from apomdp.config import build, registry
from apomdp.config.fields import BY_NAME, Surface
from apomdp.config.options import check_options
from apomdp.config.spec import SpecError, parse_spec
from apomdp.errors import ParseError, ValidationError
from apomdp.experiments.grid import condition_params
from apomdp.experiments.oracle import oracle_key
from apomdp.exploration.strategies import (
    CountBonusFamily,
    EpsilonGreedyFamily,
    InformationGainFamily,
    OracleFamily,
    PosteriorSamplingFamily,
    RMaxFamily,
)
from apomdp.learning.learners import Learning
from apomdp.rewards.state_value import StateValueFamily
from apomdp.simulation.users import ChangingUsers, NoisyUsers

SPEC = """
name = "explore"
seed = 4
trials = 5
iterations = 10
discount = 0.9

[params]
beb = { beta_v = 40 }
rmax = { m = 3 }

[[grid]]
name = "bonuses"
reward = ["svr", "beb", "rmax", "egreedy"]
oracle = true

[grid.params]
beb = { beta_v = 10 }          # overrides the top-level value in this grid
egreedy = { epsilon = 0.2 }

[[grid]]
name = "defaults"
reward = ["beb", "msvr"]
users = "noisy"
noise_share = 0.5
forgetting = 0.8
forgetting_mode = "global"
oracle = true
"""


def by_reward(entries, grid):
    return {e.condition.reward.name: e.condition for e in entries if e.grid == grid}


def test_params_tables_set_the_knobs_and_grids_override_the_top_level():
    spec = parse_spec(SPEC, "explore.toml")
    g0 = by_reward(spec.entries, "bonuses")
    beb = g0["beb"].reward
    assert isinstance(beb, CountBonusFamily) and beb.beta_v == 10.0
    assert beb.beta == pytest.approx(10.0 * (1 - 0.9))  # V units converted with the discount
    rmax = g0["rmax"].reward
    assert isinstance(rmax, RMaxFamily) and rmax.m == 3.0 and rmax.discount == 0.9
    eg = g0["egreedy"].reward
    assert isinstance(eg, EpsilonGreedyFamily) and eg.epsilon == 0.2
    g1 = by_reward(spec.entries, "defaults")
    assert g1["beb"].reward.beta_v == 40.0  # the top-level table applies in the other grid
    knobs = condition_params(g1["beb"])["reward_params"]
    assert knobs["beta_v"] == 40.0 and knobs["beta"] == pytest.approx(4.0)
    assert isinstance(g1["beb"].users, NoisyUsers) and g1["beb"].users.share == 0.5
    assert g1["beb"].learning == Learning(forgetting=0.8, forgetting_mode="global")
    assert condition_params(g1["beb"])["learning"] == {
        "forgetting": 0.8,
        "forgetting_mode": "global",
    }
    assert "reward_params" not in condition_params(g0["svr"])  # the paper's ids are unchanged


def test_oracle_true_adds_one_oracle_per_group_of_comparable_conditions():
    spec = parse_spec(SPEC, "explore.toml")
    oracles = [e for e in spec.entries if e.condition.reward.name == "oracle"]
    # Grid 0: every reward draws one V -> one oracle. Grid 1: beb (one V) and msvr (three).
    assert [(e.grid, e.condition.reward.n_functions) for e in oracles] == [
        ("bonuses", 1),
        ("defaults", 1),
        ("defaults", 3),
    ]
    for e in spec.entries:
        if e.condition.reward.name == "oracle":
            continue
        key = oracle_key(condition_params(e.condition))
        mates = [o for o in oracles if oracle_key(condition_params(o.condition)) == key]
        assert len(mates) == 1 and mates[0].grid == e.grid
        o = mates[0].condition
        assert isinstance(o.reward, OracleFamily) and o.learning == Learning()
        assert (o.seed, o.trials, o.iterations, o.users) == (
            e.condition.seed,
            e.condition.trials,
            e.condition.iterations,
            e.condition.users,
        )
    assert len(spec.entries) == 4 + 2 + 3
    no = parse_spec("[[grid]]\nreward = 'beb'\n", "x.toml")
    assert [e.condition.reward.name for e in no.entries] == ["beb"]
    top = parse_spec(
        "oracle = true\n[[grid]]\nreward = 'beb'\n[[grid]]\noracle = false\n", "x.toml"
    )
    assert [e.condition.reward.name for e in top.entries] == ["beb", "oracle", "isvr"]


def test_harder_users_learning_and_benchmarks_in_specs():
    spec = parse_spec(
        """
[[grid]]
users = "drifting"
drift = 0.02
[[grid]]
users = "abrupt"
[[grid]]
users = "abrupt"
change_at = 7
window = 12
[[grid]]
scenario = ["chain", "riverswim"]
reward = "psrl"
factored = true
""",
        "u.toml",
    )
    c = spec.conditions
    assert c[0].users == ChangingUsers(drift=0.02)
    assert c[1].users == ChangingUsers(change_at=BY_NAME["change_at"].default)
    assert c[2].users == ChangingUsers(change_at=7) and c[2].learning.window == 12
    assert c[3].scenario.name == "chain" and c[4].scenario.name == "riverswim"
    assert c[3].learning.factored and isinstance(c[3].reward, PosteriorSamplingFamily)
    assert c[3].reward.pseudo_count == registry.TUNED_DEFAULTS["psrl"]["pseudo_count"]


INVALID = [
    (
        "[[grid]]\nreward = 'rmax'\n[grid.params]\nrmax = { m = 0 }\n",
        "grid[0].params.rmax.m: must be a number in [1, 1e+06], got 0",
    ),
    ("[params]\nbogus = {}\n[[grid]]\n", "params.bogus: unknown reward 'bogus'"),
    ("[params]\nbeb = 3\n[[grid]]\n", "params.beb: must be a table of knob = number"),
    (
        "[params]\nbeb = { beta = 1 }\n[[grid]]\n",
        "params.beb.beta: unknown parameter for beb (allowed: beta_v)",
    ),
    ("[params]\nbeb = { beta_v = 'x' }\n[[grid]]\n", "params.beb.beta_v: must be a number"),
    ("[params]\nbeb = { beta_v = true }\n[[grid]]\n", "params.beb.beta_v: must be a number"),
    (
        "[params]\npsrl = { pseudo_count = 0 }\n[[grid]]\n",
        "params.psrl.pseudo_count: must be a number in (0, 1e+06], got 0",
    ),
    (
        "[[grid]]\n[grid.params]\negreedy = { epsilon = 1.5 }\n",
        "grid[0].params.egreedy.epsilon: must be a number in [0, 1], got 1.5",
    ),
    (
        "[[grid]]\n[grid.params]\nsvr = { info_weight = 3 }\n",
        "grid[0].params.svr.info_weight: unknown parameter for svr (allowed: none)",
    ),
    ("params = 3\n[[grid]]\n", "params: must be a table of reward = { knob = number, ... }"),
    ("oracle = 'yes'\n[[grid]]\n", "oracle: must be true or false, got 'yes'"),
    ("[[grid]]\noracle = 1\n", "grid[0].oracle: must be true or false, got 1"),
    ("[[grid]]\nreward = 'ucb'\n", "grid[0].reward: unknown reward 'ucb'"),
    (
        "[[grid]]\nscenario = 'chain'\nusers = 'noisy'\n",
        "grid[0].users: scenario 'chain' has its own dynamics",
    ),
    (
        "[[grid]]\nwindow = 3\nforgetting = 0.5\n",
        "grid[0].window: a window and forgetting < 1 exclude each other",
    ),
    ("[[grid]]\ndrift = 0.1\n", "grid[0].drift: only applies to drifting users"),
    ("[[grid]]\nforgetting_mode = 'row'\n", "grid[0].forgetting_mode: unknown forgetting mode"),
    ("[[grid]]\nforgetting = 0\n", "grid[0].forgetting: must be a number in (0, 1], got 0"),
    ("[[grid]]\nnoise_share = 2\nusers = 'noisy'\n", "grid[0].noise_share: must be a number"),
]


@pytest.mark.parametrize(("text", "message"), INVALID)
def test_invalid_strategy_specs_name_the_field_on_one_line(text, message):
    with pytest.raises(SpecError) as info:
        parse_spec(text, "bad.toml")
    assert isinstance(info.value, ParseError)
    assert str(info.value).startswith(f"bad.toml: {message}"), str(info.value)
    assert "\n" not in str(info.value)


# ----------------------------------------------------------------------------- registry
def test_reward_family_uses_the_tuned_defaults_and_converts_v_units():
    assert registry.REWARDS == (
        "svr",
        "isvr",
        "msvr",
        "rmax",
        "mbie-eb",
        "beb",
        "psrl",
        "isvr-ig",
        "egreedy",
        "oracle",
    )
    for name in registry.STRATEGIES:
        fam = registry.reward_family(name, discount=0.95)
        assert fam.name == name
        for key, value in registry.TUNED_DEFAULTS.get(name, {}).items():
            assert fam.params()[key] == value
    mbie = registry.reward_family("mbie-eb", params={"beta_v": 60}, discount=0.9)
    assert isinstance(mbie, CountBonusFamily) and mbie.beta == pytest.approx(6.0)
    ig = registry.reward_family("isvr-ig", params={"info_weight": 2.0}, discount=0.8)
    assert isinstance(ig, InformationGainFamily)
    assert ig.info_weight_v == pytest.approx(10.0) and ig.weight_per_bit == pytest.approx(2.0)
    isvr = registry.reward_family("isvr", params={"info_weight_v": 20.0}, discount=0.95)
    assert isinstance(isvr, StateValueFamily) and isvr.info_weight == pytest.approx(1.0)
    assert registry.reward_family("isvr", 2.5).info_weight == 2.5
    assert registry.reward_family("msvr").n_functions == 3


@pytest.mark.parametrize(
    ("name", "params", "info_weight", "field", "needle"),
    [
        ("beb", {"beta": 1.0}, None, "beta", "unknown parameter for beb (allowed: beta_v)"),
        ("rmax", {"m": 0.5}, None, "m", "must be a number in [1, 1e+06], got 0.5"),
        ("psrl", {"pseudo_count": 0.0}, None, "pseudo_count", "must be a number in (0, 1e+06]"),
        ("egreedy", {"epsilon": -0.1}, None, "epsilon", "must be a number in [0, 1]"),
        ("mbie-eb", {"beta_v": float("inf")}, None, "beta_v", "must be a number in [0, 1e+06]"),
        ("rmax", {}, 1.0, "info_weight", "rmax has no information term"),
        ("svr", {}, 2.0, "info_weight", "svr has no information term"),
        ("isvr", {"info_weight": 1.0}, 2.0, "info_weight", "given twice"),
        ("oracle", {"m": 1.0}, None, "m", "allowed: none"),
        ("ucb", {}, None, "reward", "unknown reward 'ucb'"),
    ],
)
def test_reward_family_rejects_bad_knobs_naming_them(name, params, info_weight, field, needle):
    with pytest.raises(ValidationError) as e:
        registry.reward_family(name, info_weight, params)
    assert e.value.field == field and needle in str(e.value)


def test_registry_users_and_learning_options():
    default = {k: BY_NAME[k].default for k in ("noise_share", "noise_support", "drift")}
    assert registry.users("noisy") == NoisyUsers(default["noise_share"], default["noise_support"])
    assert registry.users("noisy", noise_share=0.1, noise_support=2) == NoisyUsers(0.1, 2)
    assert registry.users("drifting") == ChangingUsers(drift=default["drift"])
    assert registry.users("abrupt", change_at=3) == ChangingUsers(change_at=3)
    # Which knob applies to which users is the option table's (refused there, by name).
    with pytest.raises(ValidationError, match="noise_share: only applies to noisy users"):
        check_options({"users": "deterministic", "noise_share": 0.2}, Surface.SPEC)
    with pytest.raises(ValidationError, match="change_at: only applies to abrupt users"):
        check_options({"users": "drifting", "change_at": 3}, Surface.SPEC)
    knobs = {"prior": 1e-2, "forgetting": 0.7, "forgetting_mode": "global"}
    learn = build.learning_of(check_options(knobs, Surface.SPEC), registry.scenario("reduced"))
    assert learn == Learning(1e-2, 0.7, "global")
    full = registry.scenario("full")
    both = check_options({"factored": True, "effects": True}, Surface.SPEC)
    learn = build.learning_of(both, full)
    assert learn == Learning(factored=True, effects=full.effects)
    assert learn.describe() == {"factored": True, "effects": [list(e) for e in full.effects]}
    with pytest.raises(ValidationError, match="effects: scenario 'reduced' declares no"):
        build.learning_of(
            check_options({"factored": True, "effects": True}, Surface.SPEC),
            registry.scenario("reduced"),
        )
    with pytest.raises(ValidationError, match="effects: only applies with --factored"):
        check_options({"effects": True}, Surface.SPEC)
    with pytest.raises(ValidationError, match="forgetting_mode: unknown forgetting mode 'row'"):
        check_options({"forgetting": 0.5, "forgetting_mode": "row"}, Surface.SPEC)
