"""Recordings of simulated trials: every decision equals the stored Parquet rows, the policy
versions equal those of a directly simulated trial, the model summaries an independent count."""

from collections import Counter
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Growing
from apomdp.config.spec import parse_spec
from apomdp.errors import ValidationError
from apomdp.experiments.grid import condition_params, run_grid
from apomdp.experiments.results import ResultStore, condition_id
from apomdp.experiments.runner import LocalRunner, run_chunk
from apomdp.recordings.mcap import DECISION_TOPIC, MODEL_TOPIC, write_recording
from apomdp.recordings.trials import policy_versions, trial_recording

SPEC = """
name = "rec"
seed = 7
[[grid]]
scenario = "reduced"
reward = ["isvr", "rmax", "psrl", "egreedy", "oracle"]
replan_every = [1, 3, 0]
trials = 3
iterations = 12
[[grid]]
scenario = "reduced"
replan_every = 2
window = 4
trials = 2
iterations = 12
[[grid]]
scenario = "reduced"
forgetting = 0.9
trials = 2
iterations = 12
[[grid]]
scenario = "reduced"
factored = true
trials = 2
iterations = 8
[[grid]]
scenario = "reduced"
observation_accuracy = 0.8
trials = 2
iterations = 8
"""

S, A, PRIOR = 9, 3, 1e-3


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A small run (every condition above, plus a growing schedule) and its conditions."""
    root = tmp_path_factory.mktemp("run")
    conditions = list(parse_spec(SPEC, "rec.toml").conditions)
    conditions.append(replace(conditions[0], schedule=Growing(3), iterations=20))
    with LocalRunner(workers=1) as runner, ResultStore(root, {}) as store:
        run_grid(conditions, runner, store)
    return root, {condition_id(c): c for c in conditions}


def rows_of(root, cid, trial):
    t = pq.read_table(root / "data" / "steps" / f"{cid}.parquet").to_pylist()
    return sorted((r for r in t if r["trial"] == trial), key=lambda r: r["iteration"])


def direct(condition, trial, monkeypatch):
    """Trial ``trial`` simulated on its own: the policy version at every act(), the actions."""
    seen = []
    act = AlphaPOMDPAgent.act

    def spy(self):
        seen.append(self.policy_version)
        return act(self)

    with monkeypatch.context() as m:
        m.setattr(AlphaPOMDPAgent, "act", spy)
        batch = run_chunk(condition, trial, trial + 1, on_step=lambda n: None)
    return seen, batch.actions[0].tolist()


def read_back(path):
    out = {DECISION_TOPIC: [], MODEL_TOPIC: []}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, decoded))
    return out


def entropy_of(counts):
    """Mean row entropy (bits) of ``(prior + N) / (S prior + sum N)``, from scratch."""
    p = (PRIOR + counts) / (S * PRIOR + counts.sum(axis=-1, keepdims=True))
    return float((-(p * np.log2(p)).sum(axis=-1)).mean())


def dense(transitions, weights=None):
    n = np.zeros((A, S, S))
    for k, (s, a, s2) in enumerate(transitions):
        n[a, s, s2] += 1.0 if weights is None else weights[k]
    return n


def effective(transitions, k, learning):
    """The learner's effective counts after the first ``k`` transitions, computed here."""
    window, decay = learning.get("window"), learning.get("forgetting")
    if window is not None:
        return dense(transitions[max(0, k - window) : k])
    if decay is None:
        return dense(transitions[:k])
    n = np.zeros((A, S, S))
    for s, a, s2 in transitions[:k]:
        n[a, s] *= decay  # pair mode: the sampled row fades, then learns
        n[a, s, s2] += 1.0
    return n


def cells_of(m):
    """A model message's cells as ``{(action, state, next_state): count}``."""
    parts = (m.cell_action, m.cell_state, m.cell_next_state, m.cell_count)
    return {(a, s, s2): c for a, s, s2, c in zip(*parts, strict=True)}


def test_every_decision_equals_the_stored_rows_and_the_versions_a_direct_run(
    run, tmp_path, monkeypatch
):
    root, conditions = run
    variables = ["satisfaction", "volume"]
    for cid, cond in conditions.items():
        params = condition_params(cond)
        for trial in range(cond.trials):
            out = tmp_path / f"{cid}-{trial}.mcap"
            rec = trial_recording(root, cid, trial)
            written = write_recording(rec, out)
            msgs = read_back(out)
            rows = rows_of(root, cid, trial)
            got = msgs[DECISION_TOPIC]
            assert written.decisions == len(got) == len(rows) == cond.iterations
            versions, actions = direct(cond, trial, monkeypatch)
            assert actions == [r["action"] for r in rows]  # the same trial
            derivable = params["reward"] != "oracle"
            for i, ((t, d), r) in enumerate(zip(got, rows, strict=True)):
                assert t == i * 1_000_000_000
                assert d.session_id == f"{cid}/{trial}"
                assert d.step == i + 1
                assert d.variables == variables
                assert tuple(d.observation) == tuple(r[f"state_{v}"] for v in variables)
                assert d.action == r["action"]
                assert d.action_name == cond.scenario.actions.name(r["action"])
                assert d.reward == r["reward"] and d.mean_entropy == r["entropy"]
                assert d.policy_version == (versions[i] if derivable else 0)
            if not derivable:
                assert "policy versions: 0 (not recorded): oracle skips re-plans" in rec.note


def test_the_versions_follow_the_schedule(run):
    _, conditions = run
    by_label = {c.label: condition_params(c) for c in conditions.values()}
    every3, _ = policy_versions(by_label["reduced QMDP ISVR t_c=every 3"])
    # iteration i acts after i samples; re-plans after samples 3, 6, 9
    assert every3.tolist() == [1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]
    never, _ = policy_versions(by_label["reduced QMDP RMAX t_c=never"])
    assert never.tolist() == [1] * 12
    growing, _ = policy_versions(by_label["reduced QMDP ISVR t_c=growing ceil(i/3)"])
    # re-plans after sample k when k % ceil(k / 3) == 0 (k < 20): 1, 2, 3, 4, 6, 9, 12, 15, 18
    due = [1, 2, 3, 4, 6, 9, 12, 15, 18]
    assert growing.tolist() == [1 + sum(k <= i for k in due) for i in range(20)]
    assert growing.tolist()[:8] == [1, 2, 3, 4, 5, 5, 6, 6]
    oracle, why = policy_versions(by_label["reduced QMDP ORACLE t_c=every 1"])
    assert oracle is None and "skips re-plans" in why


def test_model_summaries_equal_an_independent_count(run, tmp_path):
    root, conditions = run
    checked = 0
    for cid, cond in conditions.items():
        params = condition_params(cond)
        learning = params.get("learning") or {}
        if params["observation_accuracy"] != 1.0 or learning.get("factored"):
            continue
        trial = cond.trials - 1
        rows = rows_of(root, cid, trial)
        n = cond.iterations
        out = tmp_path / f"{cid}.mcap"
        write_recording(trial_recording(root, cid, trial), out)
        msgs = read_back(out)
        decisions = [d for _, d in msgs[DECISION_TOPIC]]
        models = msgs[MODEL_TOPIC]
        transitions = [(r["state"], r["action"], r["next_state"]) for r in rows]

        # a summary at step 1 and wherever a new version starts acting (known versions), and
        # the final model after the last transition
        derivable = params["reward"] != "oracle"
        starts = [
            d.step
            for k, d in enumerate(decisions)
            if k == 0 or (derivable and d.policy_version != decisions[k - 1].policy_version)
        ]
        assert [m.step for _, m in models] == [*starts, n + 1]
        for t, m in models:
            k = m.step - 1  # transitions learned
            assert t == k * 1_000_000_000
            assert m.samples == k and (m.n_states, m.n_actions, m.prior) == (S, A, PRIOR)
            counts = effective(transitions, k, learning)
            cells = cells_of(m)
            got = dense([(s, a, s2) for a, s, s2 in cells], list(cells.values()))
            np.testing.assert_allclose(got, counts, rtol=1e-12, atol=0)
            assert m.effective_samples == pytest.approx(counts.sum(), rel=1e-12)
            if k < n:  # the acting-time model: exactly the stored entropy
                assert m.mean_entropy == rows[k]["entropy"]
                assert m.policy_version == decisions[k].policy_version
            else:
                assert m.mean_entropy == pytest.approx(entropy_of(counts), rel=1e-12)
                assert m.policy_version == decisions[-1].policy_version
        if learning.get("window") is None and learning.get("forgetting") is None:
            counted = Counter((a, s, s2) for s, a, s2 in transitions)
            assert cells_of(models[-1][1]) == {k: float(c) for k, c in counted.items()}
        checked += 1
    assert checked == 18  # 15 strategies x schedules, the window, forgetting, growing


def test_no_model_summaries_where_the_learner_cannot_be_rebuilt(run):
    root, conditions = run
    for cid, cond in conditions.items():
        params = condition_params(cond)
        if params["observation_accuracy"] != 1.0:
            why = "no model summaries: the agent learned from noisy observations"
        elif (params.get("learning") or {}).get("factored"):
            why = "no model summaries: a factored model has no flat cells to summarise"
        else:
            continue
        rec = trial_recording(root, cid, 1)
        assert rec.models == () and len(rec.decisions) == 8
        assert rec.note.startswith(why)


def test_bad_choices_name_the_field(run):
    root, conditions = run
    cid = next(iter(conditions))
    with pytest.raises(ValidationError, match=r"^condition: required: .* has 20 conditions \("):
        trial_recording(root, None, 0)
    with pytest.raises(ValidationError, match=r"^condition: unknown condition 'abc' in .*"):
        trial_recording(root, "abc", 0)
    with pytest.raises(ValidationError) as info:
        trial_recording(root, cid, 3)
    assert str(info.value) == f"trial: must be in 0..2 (condition {cid} has 3 trials), got 3"
    with pytest.raises(ValidationError, match=r"^trial: required: condition \w+ has 3 trials"):
        trial_recording(root, cid, None)
