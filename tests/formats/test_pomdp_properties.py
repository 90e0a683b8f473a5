"""Property-based tests of the ``.pomdp`` reader and writer.

- Round trip: any valid model (small sizes, named or counted spaces, stochastic ``T`` and
  ``Z``, rewards of any magnitude the value bound allows) written by :func:`write_pomdp` reads
  back to bitwise the same arrays.
- Refuse or accept, never crash: a valid text mutated (tokens deleted, inserted, replaced,
  characters inserted, the text cut short, huge numbers) is either a valid model or a one-line
  :class:`ParseError` / :class:`ValidationError`; never another exception, never slow.

Derandomized (the examples are the same on every run) and bounded by a deadline per example.
"""

import re
import sys

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.pomdp_file import PomdpFile, parse_pomdp, write_pomdp
from apomdp.problem.model import TabularPOMDP

PROPERTY = settings(
    max_examples=100,
    derandomize=True,
    deadline=2000,  # ms per example: a hang or a huge allocation fails the test
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)
#: A small memory limit for the mutated texts: a mutated count (``states: 99999``) is refused
#: instead of allocating and checking gigabytes.
FUZZ_MAX_BYTES = 2**24

# Names from letters no reserved word uses, digits (a name may look like an index: names take
# precedence) and '-', '_', '.'.
NAME = st.text(alphabet="abxyz019_-.", min_size=1, max_size=4)


def names(n: int) -> st.SearchStrategy[tuple[str, ...] | None]:
    lists = st.lists(NAME, min_size=n, max_size=n, unique=True)
    if n == 1:  # a single all-digit name would read as a count
        lists = lists.filter(lambda xs: not xs[0].isdigit())
    return st.one_of(st.none(), lists.map(tuple))


def stochastic(draw: st.DrawFn, shape: tuple[int, ...]) -> np.ndarray:
    """Rows of non-negative weights (at least one positive per row), normalised."""
    n = int(np.prod(shape[:-1]))
    rows = []
    for _ in range(n):
        w = draw(st.lists(st.integers(0, 7), min_size=shape[-1], max_size=shape[-1]))
        if sum(w) == 0:
            w[draw(st.integers(0, shape[-1] - 1))] = 1
        rows.append(w)
    arr = np.array(rows, dtype=np.float64).reshape(shape)
    return arr / arr.sum(axis=-1, keepdims=True)


@st.composite
def models(draw: st.DrawFn) -> TabularPOMDP:
    n_s, n_a, n_o = draw(st.integers(1, 5)), draw(st.integers(1, 4)), draw(st.integers(1, 4))
    gamma = draw(st.one_of(st.sampled_from([0.0, 0.5, 0.95, 1.0]), st.floats(0.0, 0.999)))
    # rewards of any magnitude whose value bound |R| / (1 - gamma) is a finite float
    bound = sys.float_info.max * (1.0 - gamma) if gamma < 1.0 else sys.float_info.max
    reward = st.one_of(
        st.floats(-1e6, 1e6),
        st.floats(-bound, bound, allow_nan=False, allow_infinity=False),
        st.sampled_from([0.0, -0.0, 5e-324, 1 / 3]),
    )
    r = np.array(draw(st.lists(reward, min_size=n_s * n_a, max_size=n_s * n_a))).reshape(n_s, n_a)
    return TabularPOMDP(
        stochastic(draw, (n_a, n_s, n_s)),
        r,
        stochastic(draw, (n_a, n_s, n_o)),
        gamma,
        stochastic(draw, (n_s,)),
        draw(names(n_s)),
        draw(names(n_a)),
        draw(names(n_o)),
    )


def bits(x: np.ndarray) -> bytes:
    return np.ascontiguousarray(x).tobytes()


@settings(PROPERTY, max_examples=200)
@given(models())
def test_written_models_read_back_to_the_same_arrays(m: TabularPOMDP) -> None:
    text = write_pomdp(m)
    f = parse_pomdp(text)
    assert f.warnings == ()
    for field in ("transitions", "rewards", "observations", "initial_belief"):
        a, b = getattr(m, field), getattr(f.model, field)
        assert a.shape == b.shape and bits(a) == bits(b), field
    assert f.model.discount == m.discount
    assert (f.model.state_names, f.model.action_names, f.model.observation_names) == (
        m.state_names,
        m.action_names,
        m.observation_names,
    )
    assert write_pomdp(f.model) == text


# ------------------------------------------------------------------ mutations
BIG = "1" + "0" * 5000
VOCAB = [
    *("T:", "O:", "R:", ":", "*", "discount:", "values:", "states:", "actions:"),
    *("observations:", "start:", "start include:", "start exclude:", "uniform", "identity"),
    *("reward", "cost", "0", "1", "2", "3", "0.5", "-1", "01", "1e308", "-1e308", "8e306"),
    *("1e999", "nan", "inf", "-0", BIG, "0" * 5000 + "1", "0." + "1" * 5000, "99999"),
    *("1000000", "#", "# a comment\n", "\n", "\r", "\ufeff", "\x00", "é", "a", "x", "-.", "_"),
]
TOKEN_RE = re.compile(r"\n|[^\S\n]+|\S+")


@st.composite
def mutated(draw: st.DrawFn) -> str:
    """A written model's text with a few token- or character-level mutations."""
    text = write_pomdp(draw(models()))
    toks = TOKEN_RE.findall(text)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "replace", "char", "cut"]))
        i = draw(st.integers(0, max(len(toks) - 1, 0)))
        if op == "delete" and toks:
            del toks[i]
        elif op == "insert":
            toks[i:i] = [" ", draw(st.sampled_from(VOCAB)), " "]
        elif op == "replace" and toks:
            toks[i] = draw(st.sampled_from(VOCAB))
        elif op == "char":
            flat = "".join(toks)
            k = draw(st.integers(0, len(flat)))
            toks = TOKEN_RE.findall(flat[:k] + draw(st.characters()) + flat[k:])
        elif op == "cut":
            flat = "".join(toks)
            toks = TOKEN_RE.findall(flat[: draw(st.integers(0, len(flat)))])
    return "".join(toks)


def refused_or_accepted(text: str) -> PomdpFile | None:
    """Parse ``text``: a valid model, or a one-line typed error (returns ``None``)."""
    try:
        return parse_pomdp(text, "fuzz.pomdp", max_bytes=FUZZ_MAX_BYTES)
    except (ParseError, ValidationError) as e:
        message = str(e)
        assert "\n" not in message and len(message) < 1000, message
        if isinstance(e, ParseError):
            lines = text.replace("\r\n", "\n").replace("\r", "\n").count("\n") + 1
            assert e.line is None or 1 <= e.line <= lines
        return None


@settings(PROPERTY, max_examples=400)
@given(mutated())
def test_mutated_texts_are_refused_or_accepted_never_a_crash(text: str) -> None:
    f = refused_or_accepted(text)
    if f is not None:  # accepted: a valid model
        assert np.all(np.isfinite(f.model.rewards))
        np.testing.assert_allclose(f.model.transitions.sum(axis=-1), 1.0, atol=1e-6)


@settings(PROPERTY, max_examples=100)
@given(st.lists(st.sampled_from([*VOCAB, " ", "\n"]), max_size=30).map(" ".join))
def test_token_soups_without_a_model_are_refused_or_accepted(text: str) -> None:
    refused_or_accepted(text)
