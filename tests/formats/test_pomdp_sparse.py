"""Reading ``T`` sparse: the same model as the dense reader, bit for bit, in a fraction of the
memory; and the sparse model through the solvers, the evaluation, the writer and the CLI."""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.cli.main import main
from apomdp.errors import ParseError, ValidationError
from apomdp.formats import parse_pomdp, read_pomdp, write_pomdp
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.simulation.pomdp_rollout import evaluate_policy
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver
from tests.paths import BENCHMARKS

needs_benchmarks = pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="benchmark folder missing")

#: The files both readers refuse (with the same message).
REFUSED = {"mini-hall2.pomdp", "parr95.95.pomdp"}


def same_model(dense: TabularPOMDP, sparse: SparsePOMDP) -> None:
    ptr, idx, val = dense.csr()
    assert isinstance(sparse, SparsePOMDP)
    for mine, theirs in ((sparse.t_ptr, ptr), (sparse.t_idx, idx), (sparse.t_val, val)):
        assert mine.tobytes() == theirs.tobytes()
    for name in ("rewards", "observations", "initial_belief"):
        assert getattr(sparse, name).tobytes() == getattr(dense, name).tobytes(), name
    assert sparse.discount == dense.discount
    assert (sparse.state_names, sparse.action_names, sparse.observation_names) == (
        dense.state_names, dense.action_names, dense.observation_names)  # fmt: skip


def benchmark_files() -> list[str]:
    if not BENCHMARKS.is_dir():
        return []
    return sorted(p.name for p in BENCHMARKS.iterdir() if p.suffix.lower() == ".pomdp")


@needs_benchmarks
@pytest.mark.parametrize("name", benchmark_files())
def test_every_benchmark_reads_sparse_to_the_dense_readers_model(name):
    path = BENCHMARKS / name
    if name in REFUSED:
        with pytest.raises(ParseError) as dense:
            read_pomdp(path)
        with pytest.raises(ParseError) as sparse:
            read_pomdp(path, sparse=True)
        assert str(sparse.value) == str(dense.value)
        return
    dense_file, sparse_file = read_pomdp(path), read_pomdp(path, sparse=True)
    same_model(dense_file.model, sparse_file.model)
    assert sparse_file.warnings == dense_file.warnings  # renormalised rows: the same ones


# ------------------------------------------------------------------ the dense reader as oracle
HEAD = "discount: 0.9\nstates: 3\nactions: p q\nobservations: 1\nO: * uniform\nR: * : * : * : * 1\n"
STATE = st.sampled_from(["0", "1", "2", "*"])
ACTION = st.sampled_from(["p", "q", "*"])
PROB = st.sampled_from(["0", "0.25", "0.5", "1", "0.3333333", "-0.5", "0.5000001"])
ENTRY = st.one_of(
    st.tuples(ACTION, STATE, STATE, PROB).map(lambda t: f"T: {t[0]} : {t[1]} : {t[2]} {t[3]}"),
    st.tuples(ACTION, STATE, st.lists(PROB, min_size=3, max_size=3)).map(
        lambda t: f"T: {t[0]} : {t[1]} {' '.join(t[2])}"),
    st.tuples(ACTION, STATE).map(lambda t: f"T: {t[0]} : {t[1]} uniform"),
    st.tuples(ACTION, st.sampled_from(["identity", "uniform", "0 1 0 0 0 1 1 0 0"])).map(
        lambda t: f"T: {t[0]}\n{t[1]}"),
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(st.lists(ENTRY, min_size=1, max_size=8))
def test_any_sequence_of_t_entries_reads_as_the_dense_reader_reads_it(entries):
    """Overrides, wildcards, rows and matrices: the same model, or the same error."""
    text = HEAD + "\n".join(entries) + "\n"
    try:
        dense = parse_pomdp(text)
    except ParseError as e:
        with pytest.raises(ParseError) as sparse_error:
            parse_pomdp(text, sparse=True)
        assert str(sparse_error.value) == str(e)
        return
    sparse = parse_pomdp(text, sparse=True)
    assert isinstance(dense.model, TabularPOMDP)
    same_model(dense.model, sparse.model)
    assert sparse.warnings == dense.warnings


def test_a_later_row_clears_the_cells_before_it_and_zeros_are_not_stored():
    text = HEAD + "T: * identity\nT: p : 0 : 2 0.5\nT: p : 0 : 0 0.5\nT: q : 1\n0 0 1\n"
    model = parse_pomdp(text, sparse=True).model
    assert isinstance(model, SparsePOMDP)
    # p: row 0 = {0: .5, 2: .5} (the identity's 1 overridden), rows 1, 2 identity;
    # q: rows 0, 2 identity, row 1 replaced by {2: 1} (its identity cell cleared)
    assert model.t_ptr.tolist() == [0, 2, 3, 4, 5, 6, 7]
    assert model.t_idx.tolist() == [0, 2, 1, 2, 0, 2, 2]
    assert model.t_val.tolist() == [0.5, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0]
    assert model.nnz == 7


# ------------------------------------------------------------------ big: auto, memory
def chain_text(n: int) -> str:
    """A ring of ``n`` states: ``go`` moves one step on (0.9) or stays, ``stay`` stays; the
    reward is 1 in the last state; a noisy sensor says whether the state is the last."""
    lines = [
        f"discount: 0.95\nstates: {n}\nactions: go stay\nobservations: near far",
        "T: stay identity",
    ]
    lines += [f"T: go : {s} : {(s + 1) % n} 0.9\nT: go : {s} : {s} 0.1" for s in range(n)]
    lines += ["O: * : * : far 1", f"O: * : {n - 1} : near 0.8", f"O: * : {n - 1} : far 0.2"]
    lines += [f"R: * : {n - 1} : * : * 1"]
    return "\n".join(lines) + "\n"  # fmt: skip


def test_a_model_too_big_for_the_dense_reader_is_read_sparse_in_little_memory():
    text = chain_text(3000)  # dense T: 2 x 3000 x 3000 = 144 MB (peak about 450 MB)
    limit = 256 * 2**20
    with pytest.raises(ParseError, match=r"over the reader's memory limit of 256 MiB"):
        parse_pomdp(text, max_bytes=limit, sparse=False)
    tracemalloc.start()
    try:
        f = parse_pomdp(text, max_bytes=limit)  # auto: sparse, as the dense one does not fit
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    model = f.model
    assert isinstance(model, SparsePOMDP)
    assert model.nnz == 3000 + 2 * 3000
    assert peak < 40 * 2**20
    np.testing.assert_array_equal(model.rewards[:, 0], (np.arange(3000) == 2999).astype(float))
    with pytest.raises(ValidationError, match=r"^T: 2 x 3000 x 3000 dense transitions need"):
        model.to_dense(max_bytes=2**20)


def test_a_sparse_reads_cells_count_against_the_memory_limit():
    text = HEAD.replace("states: 3", "states: 200") + "T: * uniform\n"
    with pytest.raises(ParseError, match=r"T: more than 80,000 transition cells set.*memory limit"):
        parse_pomdp(text, max_bytes=2**20 + 4 * len(text) * 32, sparse=True)


# ------------------------------------------------------------------ through the solvers
@needs_benchmarks
def test_sarsop_and_qmdp_on_the_sparse_model_give_the_dense_models_results():
    path = BENCHMARKS / "RockSample_4_4.pomdp"  # 257 states: above the dense-only shortcuts
    dense, sparse = read_pomdp(path).model, read_pomdp(path, sparse=True).model
    solver = SARSOPSolver(max_iterations=40)
    a, b = solver.solve(dense), solver.solve(sparse)
    assert (a.lower, a.upper) == (b.lower, b.upper)
    np.testing.assert_array_equal(a.policy.alphas, b.policy.alphas)
    qa, qb = QMDPSolver().solve(dense), QMDPSolver().solve(sparse)
    np.testing.assert_allclose(qa.policy.alphas, qb.policy.alphas, rtol=0, atol=1e-9)


@needs_benchmarks
def test_the_evaluation_of_a_sparse_model_agrees_with_the_dense_one_and_with_hand_values():
    tiger = read_pomdp(BENCHMARKS / "Tiger.pomdp", sparse=True).model
    listen = tiger.action_names.index("listen")
    from apomdp.policies.alpha_vectors import AlphaVectorPolicy

    always = AlphaVectorPolicy(np.zeros((1, 2)), np.array([listen]))
    ev = evaluate_policy(tiger, always, 50, horizon=40)
    g = tiger.discount
    assert ev.mean == pytest.approx(-(1 - g**40) / (1 - g), abs=1e-9)  # -1 per listen
    path = BENCHMARKS / "RockSample_4_4.pomdp"
    dense, sparse = read_pomdp(path).model, read_pomdp(path, sparse=True).model
    policy = QMDPSolver().solve(dense).policy
    ed, es = (evaluate_policy(m, policy, 400, seed=3) for m in (dense, sparse))
    assert abs(ed.mean - es.mean) < 1.5 * (ed.ci95 + es.ci95)


def test_a_sparse_model_writes_and_reads_back_bit_for_bit():
    model = parse_pomdp(chain_text(50), sparse=True).model
    text = write_pomdp(model)
    assert "T: go : 0 : 1 0.9" in text.replace("  ", " ")
    again = parse_pomdp(text, sparse=True).model
    same_model(parse_pomdp(text).model, again)  # type: ignore[arg-type]
    assert isinstance(again, SparsePOMDP)
    for name in ("t_ptr", "t_idx", "t_val", "rewards", "observations", "initial_belief"):
        assert getattr(again, name).tobytes() == getattr(model, name).tobytes(), name


def test_the_cli_solves_and_describes_a_model_only_the_sparse_reader_can_hold(tmp_path, capsys):
    path = tmp_path / "ring.pomdp"
    path.write_text(chain_text(7000))  # dense T needs 2.45 GB to read: over the 2 GiB limit
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["sparse"] and info["states"] == 7000 and info["absorbing_states"] == 0
    assert info["transition_density"] == pytest.approx(21000 / (2 * 7000 * 7000))
    code = main(["solve", str(path), "--solver", "qmdp", "--simulate", "20", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["states"] == 7000 and out["lower"] <= out["upper"]
