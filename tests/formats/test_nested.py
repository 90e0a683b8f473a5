import math

from apomdp.formats.nested import find_leaf


def test_find_leaf_names_the_first_match_by_its_path():
    data = {"name": "x", "grid": [{"prior": 1.0}, {"prior": math.inf, "m": [1, 2, math.nan]}]}
    non_finite = lambda v: isinstance(v, float) and not math.isfinite(v)  # noqa: E731
    assert find_leaf(data, non_finite) == ("grid[1].prior", math.inf)
    path, value = find_leaf({"a": (0.0, math.nan)}, non_finite)
    assert path == "a[1]" and math.isnan(value)
    assert find_leaf({"a": [1.0, 2.0]}, non_finite) is None
    assert find_leaf(math.inf, non_finite) == ("", math.inf)
    assert find_leaf([], non_finite) is None
