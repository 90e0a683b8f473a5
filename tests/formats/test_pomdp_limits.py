"""The ``.pomdp`` reader on hostile input: sizes, huge numbers, endless files, overflowing rewards.

Every refusal is a one-line :class:`ParseError` naming the line (where there is one) and the
limit, reached before anything large is allocated.
"""

import os
import threading
import time
import tracemalloc

import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.pomdp_file import MAX_BYTES, parse_pomdp, read_pomdp
from apomdp.formats.pomdp_reader import TEXT_BYTES_PER_CHAR, read_cost

HEAD = "discount: 0.9\nstates: {s}\nactions: {a}\nobservations: {o}\n"
TIGERISH = """\
discount: 0.95
states: 2
actions: 1
observations: 1
T: 0 identity
O: 0 uniform
R: 0 : * : * : * 1
"""


def refused(text: str, **kw: int | bool) -> ParseError:
    """The error of parsing ``text``, which must come fast and without a large allocation."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(ParseError) as info:
            parse_pomdp(text, "big.pomdp", **kw)  # type: ignore[arg-type]
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert time.perf_counter() - t0 < 5.0
    assert peak < 64 * 2**20, f"allocated {peak} bytes before refusing"
    message = str(info.value)
    assert "\n" not in message and len(message) < 400, message
    return info.value


def test_the_default_limit_is_2_gib():
    assert MAX_BYTES == 2 * 1024**3


# ------------------------------------------------------------------ declared sizes
def test_a_million_states_is_refused_at_the_states_line():
    e = refused(HEAD.format(s=1_000_000, a=1, o=1), sparse=False)
    assert e.line == 2
    assert str(e).startswith("big.pomdp:2: states: 1000000 states x 1 actions x 1 observations")
    assert "over the reader's memory limit of 2 GiB" in str(e)
    assert "TiB" in str(e)  # what it would have needed


def test_30000_states_with_2_actions_is_refused():
    e = refused(HEAD.format(s=30_000, a=2, o=1), sparse=False)
    assert e.line == 2 and "1,800,000,000 numbers" in str(e) and "2 GiB" in str(e)


def test_declarations_whose_dense_t_does_not_fit_are_read_sparse():
    """By default the dense T's size refuses nothing: T is then read sparse, its cells counted
    as they come (the rest of the declarations must fit as before)."""
    e = refused(HEAD.format(s=30_000, a=2, o=1))
    assert str(e) == "big.pomdp: T: no transition probabilities given (no 'T:' entry)"
    e = refused(HEAD.format(s=30_000, a=2, o=30_000))  # O: 2 x 30000 x 30000 still dense
    assert e.line == 2 and "(O 1,800,000,000)" in str(e) and "T has" not in str(e)


def test_the_largest_declaration_is_the_one_named():
    text = "discount: 0.9\nstates: 3\nactions: 2\nobservations: 300000000\n"
    e = refused(text)
    assert e.line == 4 and str(e).startswith("big.pomdp:4: observations: ")


def test_declarations_are_checked_whatever_their_order():
    text = "states: 100000\nobservations: 2\ndiscount: 0.9\nactions: 1\n"
    assert refused(text, sparse=False).line == 1


def test_max_bytes_overrides_the_limit():
    need = read_cost(2, 1, 1) + TEXT_BYTES_PER_CHAR * len(TIGERISH)
    assert parse_pomdp(TIGERISH, max_bytes=need).model.n_states == 2
    e = refused(TIGERISH, max_bytes=need - 1, sparse=False)
    assert e.line == 2 and "limit of" in str(e)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_max_bytes_must_be_a_positive_integer(bad):
    with pytest.raises(ValidationError, match="max_bytes: must be an integer >= 1"):
        parse_pomdp(TIGERISH, max_bytes=bad)


def test_a_reward_that_needs_dense_tables_is_refused_at_its_line():
    # T and O fit (8 MB each); a dense R(a, s, s', o) would be 8 GB per action
    text = HEAD.format(s=1000, a=2, o=1000) + "T: * uniform\nO: * uniform\nR: * : * : * : 0 1\n"
    e = refused(text)
    assert e.line == 7
    assert "dense 1000 x 1000 x 1000 table per action (2 action(s) here, about 14.9 GiB)" in str(e)
    assert "over the reader's memory limit of 2 GiB" in str(e)


def test_the_reward_budget_counts_each_action_table():
    # room for exactly one dense R table (with the expectation's temporaries), not for two
    s, a, o = 20, 2, 20
    body = "T: * uniform\nO: * uniform\nR: 0 : * : * : 0 1\nR: 1 : * : * : 0 1\n"
    text = HEAD.format(s=s, a=a, o=o) + body
    one = read_cost(s, a, o) + TEXT_BYTES_PER_CHAR * len(text) + 17 * s * s * o
    e = refused(text, max_bytes=one)
    assert e.line == 8 and "(2 action(s) here" in str(e)
    f = parse_pomdp(text, max_bytes=one + 8 * s * s * o)
    np.testing.assert_array_equal(f.model.rewards, parse_pomdp(text).model.rewards)
    np.testing.assert_allclose(f.model.rewards, 1 / o)


def test_a_reward_without_end_state_or_observation_needs_no_dense_table():
    s, a, o = 20, 2, 20
    text = HEAD.format(s=s, a=a, o=o) + "T: * uniform\nO: * uniform\nR: * : * : * : * 1\n"
    f = parse_pomdp(text, max_bytes=read_cost(s, a, o) + TEXT_BYTES_PER_CHAR * len(text))
    np.testing.assert_array_equal(f.model.rewards, np.ones((s, a)))


# ------------------------------------------------------------------ long texts
def test_a_text_over_the_character_limit_is_refused_before_it_is_split():
    e = refused("x" * 1001, max_bytes=TEXT_BYTES_PER_CHAR * 1000)
    assert "the text has 1,001 characters, over the limit of 1,000 characters" in str(e)


def test_a_file_over_the_limit_is_refused_from_its_size(tmp_path):
    path = tmp_path / "big.pomdp"
    path.write_text(TIGERISH + "# padding\n" * 1000)
    with pytest.raises(ParseError, match=r"has 10,\d+ bytes, over the limit of 1,000 bytes"):
        read_pomdp(path, max_bytes=TEXT_BYTES_PER_CHAR * 1000)
    assert read_pomdp(path).model.n_states == 2


def test_dev_zero_is_not_a_text_file():
    t0 = time.perf_counter()
    with pytest.raises(ParseError) as info:
        read_pomdp("/dev/zero")
    assert str(info.value) == "/dev/zero: not a text file (a NUL byte at offset 0)"
    assert time.perf_counter() - t0 < 2.0


def test_an_endless_pipe_is_read_up_to_the_limit_only(tmp_path):
    fifo = tmp_path / "endless"
    os.mkfifo(fifo)

    def feed() -> None:
        try:
            with open(fifo, "wb") as f:
                while True:
                    f.write(b"# an endless comment\n" * 4096)
        except (BrokenPipeError, OSError):
            pass

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    with pytest.raises(ParseError, match=r"endless: the text is longer, over the limit of "):
        read_pomdp(fifo, max_bytes=TEXT_BYTES_PER_CHAR * 2**20)
    writer.join(timeout=10)
    assert not writer.is_alive()


def test_a_folder_is_one_line(tmp_path):
    with pytest.raises(ParseError, match="cannot read the file: Is a directory"):
        read_pomdp(tmp_path)


# ------------------------------------------------------------------ huge numbers
BIG = "1" + "0" * 5000  # over Python's 4,300-digit limit of int(str)


def test_a_count_over_the_int_string_limit_names_its_line():
    e = refused(f"discount: 0.9\nstates: {BIG}\nactions: 1\nobservations: 1\n")
    assert e.line == 2 and "(5001 characters) states: a count of more than 18 digits" in str(e)


@pytest.mark.parametrize(
    "entry",
    [f"T: 0 : {BIG} : 0 1", f"T: {BIG} identity", f"R: 0 : 0 : {BIG} : 0 1", f"start: {BIG}"],
    ids=["state", "action", "end state", "start"],
)
def test_an_index_over_the_int_string_limit_names_its_line(entry):
    e = refused(TIGERISH + entry + "\n")
    assert e.line == 8 and "out of range" in str(e) and "(5001 characters)" not in str(e)
    assert f"index 1{'0' * 39}... out of range" in str(e)


def test_a_number_over_the_int_string_limit_is_quoted_short():
    e = refused(TIGERISH.replace("identity", f"\n{BIG} 0\n0 1"))
    assert e.line == 6 and "expected a number, got '1000" in str(e)
    assert "(5001 characters)" in str(e)


def test_leading_zeros_do_not_hit_the_int_string_limit():
    text = TIGERISH.replace("states: 2", "states: " + "0" * 5000 + "2")
    text = text.replace("R: 0 : * :", "R: 0 : " + "0" * 5000 + "1 :")
    f = parse_pomdp(text)
    assert f.model.rewards.tolist() == [[0.0], [1.0]]


# ------------------------------------------------------------------ rewards that overflow
@pytest.mark.parametrize("reward", ["1e308", "-1e308", "8.99e306"])
def test_a_reward_whose_value_bound_overflows_is_refused_at_its_line(reward):
    e = refused(TIGERISH.replace("* : * : * 1", f"1 : * : * {reward}"))
    assert e.line == 7
    assert f"reward '{reward}' is too large for discount 0.95" in str(e)
    assert "|R| / (1 - discount) overflows (|R| must be at most 8.988e+306)" in str(e)


def test_the_offending_token_of_a_reward_matrix_is_located():
    text = TIGERISH.replace("R: 0 : * : * : * 1", "R: 0 : 1\n1\n2e308\n").replace(
        "discount: 0.95", "discount: 0.0"
    )
    # 2e308 is not even a float: it is refused as a number, at its line
    assert refused(text).line == 9
    text = text.replace("2e308", "1e308").replace("discount: 0.0", "discount: 0.5")
    e = refused(text)
    assert e.line == 9 and "reward '1e308'" in str(e)


def test_rewards_just_under_the_bound_are_kept():
    f = parse_pomdp(TIGERISH.replace("* : * : * 1", "1 : * : * 8.98e306"))
    assert f.model.rewards.tolist() == [[0.0], [8.98e306]]


def test_without_discount_any_finite_reward_is_kept():
    f = parse_pomdp(TIGERISH.replace("0.95", "1").replace("* : * : * 1", "1 : * : * 1e308"))
    assert f.model.rewards.tolist() == [[0.0], [1e308]]


def test_an_expected_reward_that_overflows_names_the_reward_line(recwarn):
    m, m2 = "1.7976931348623157e308", "1.797693134862315e308"
    text = (
        "discount: 1\nstates: 2\nactions: 1\nobservations: 1\n"
        "T: 0\n0.50000000005 0.50000000005\n0.5 0.5\nO: 0 uniform\n"
        f"R: 0 : 0 : 0 : * {m}\nR: 0 : 0 : 1 : * {m2}\n"
    )
    e = refused(text)
    assert e.line == 10 and "the expected reward of action 0, state 0 overflows" in str(e)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
