"""Property-based test of the spec reader: any TOML-ish text is a spec or a typed error.

:func:`parse_spec` on generated texts (table headers, ``key = value`` lines with the spec's keys
and TOML literals of every type, valid and not, and junk lines) either expands to an
:class:`ExperimentSpec` or raises a one-line :class:`SpecError` / :class:`ValidationError`;
never another exception, never slow. Derandomized, with a deadline per example.
"""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from apomdp.config.spec import ExperimentSpec, parse_spec, spec_knobs
from apomdp.errors import ValidationError

PROPERTY = settings(
    max_examples=250,
    derandomize=True,
    deadline=3000,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)

KEYS = [*spec_knobs(), "name", "description", "params", "oracle", "grid", "junk", "rmax", "m"]
KEYS += ['"x\\ny"', '"\\u2028"', '"é"', "'a b'"]  # quoted keys may hold any character
LITERALS = [
    *("0", "1", "2", "-3", "20", "0.5", "1.0", "10000001", "9223372036854775807"),
    *("9223372036854775808", "0x" + "f" * 20, "1" + "0" * 5000, "1e308", "inf", "nan", "-0.0"),
    *("true", "false", "''", "'x.toml'", "'qmdp'", "'sarsop'", "'pbvi'", "'svr'", "'isvr'"),
    *("'msvr'", "'rmax'", "'beb'", "'oracle'", "'reduced'", "'full'", "'real'", "'riverswim'"),
    *("'stochastic'", "'noisy'", "'drifting'", "'abrupt'", "'vi'", "'pi'", "'global'", "'é'"),
    *("[1, 20]", "['qmdp', 'sarsop']", "['svr', 'isvr']", "[]", "[[1]]", "[1, 1]", "[0.5, 2]"),
    *("{m = 2}", "{rmax = {m = 2}}", "{beb = {beta_v = 40}}", "{}", "{a = 1}"),
    "[" * 70 + "]" * 70,
    "1979-05-27",
]
HEADERS = ["[[grid]]", "[grid]", "[params]", "[grid.params]", "[[grid.params]]", "[params.rmax]"]
JUNK = ["=", "[[", "'unterminated", "key", "# comment", "a.b = 1", "[[grid]] x", ""]

VALUES = st.sampled_from(LITERALS)


def _literal(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)  # str (quoted), int, float


#: Per knob: its default written as TOML (a valid value), so generated specs reach the checks
#: of combinations and the building of conditions, not only the per-value checks.
GOOD = {k.name: _literal(k.default) for k in spec_knobs().values() if k.default is not None}
GOOD |= {"solver": "['qmdp', 'sarsop']", "reward": "['svr', 'rmax']", "trials": "3"}


def value_for(key: str) -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from([GOOD[key]] * 3), VALUES) if key in GOOD else VALUES


PAIRS = st.lists(
    st.sampled_from(KEYS).flatmap(lambda k: st.tuples(st.just(k), value_for(k))),
    max_size=5,
    unique_by=lambda kv: kv[0],
).map(dict)


def table(pairs: dict[str, str]) -> list[str]:
    return [f"{k} = {v}" for k, v in pairs.items()]


@st.composite
def texts(draw: st.DrawFn) -> str:
    """Top-level keys, one or two ``[[grid]]`` tables, maybe a params table, maybe junk."""
    lines = table(draw(PAIRS))
    for _ in range(draw(st.integers(0, 2))):
        lines += ["[[grid]]", *table(draw(PAIRS))]
        if draw(st.integers(0, 3)) == 0:
            lines += ["[grid.params]", *table(draw(PAIRS))]
    if draw(st.integers(0, 3)) == 0:
        at = draw(st.integers(0, len(lines)))
        lines.insert(at, draw(st.sampled_from([*HEADERS, *JUNK])))
    return "\n".join(lines) + "\n"


@PROPERTY
@given(texts())
def test_any_text_is_a_spec_or_a_one_line_error(text: str) -> None:
    try:
        spec = parse_spec(text, "fuzz.toml")
    except ValidationError as e:  # SpecError included
        assert "\n" not in str(e), str(e)
        return
    assert isinstance(spec, ExperimentSpec)
    assert len(spec.entries) >= 1 and spec.grids
