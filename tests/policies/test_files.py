import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.policies.files import policy_to_xml, read_policy, write_policy

FORMATS = [".policy", ".json"]

# Floats whose decimal form is awkward: inexact decimals, the extremes, a subnormal, -0.0.
AWKWARD = [0.1, 1 / 3, -2 / 7, 1e-300, 5e-324, -0.0, 1.7976931348623157e308, -123456.789e-5]


def bits(x: np.ndarray) -> bytes:
    return np.ascontiguousarray(x).tobytes()


def random_policy(k: int, s: int, seed: int = 0) -> AlphaVectorPolicy:
    """``k`` vectors over ``s`` states, entries of very different magnitudes."""
    rng = np.random.default_rng(seed)
    alphas = rng.normal(size=(k, s)) * 10.0 ** rng.integers(-8, 9, size=(k, s))
    flat = alphas.reshape(-1)
    flat[: min(len(AWKWARD), flat.size)] = AWKWARD[: flat.size]
    return AlphaVectorPolicy(alphas, rng.integers(0, 5, size=k))


# ------------------------------------------------------------------------------ round trips
@pytest.mark.parametrize("suffix", FORMATS)
@pytest.mark.parametrize(("k", "s"), [(1, 1), (1, 8), (9, 4), (40, 13)])
def test_round_trip_is_bit_exact(tmp_path, suffix, k, s):
    pol = random_policy(k, s, seed=k * 100 + s)
    path = tmp_path / f"p{suffix}"
    write_policy(pol, path)
    back = read_policy(path)
    assert back.alphas.shape == (k, s) and back.n_vectors == k
    assert back.alphas.dtype == np.float64 and back.actions.dtype == np.int64
    assert bits(back.alphas) == bits(pol.alphas)  # -0.0 and the subnormal included
    np.testing.assert_array_equal(back.actions, pol.actions)


@pytest.mark.parametrize("suffix", FORMATS)
def test_read_back_policy_acts_and_values_the_same(tmp_path, suffix):
    rng = np.random.default_rng(7)
    pol = AlphaVectorPolicy(rng.normal(size=(25, 6)) * 50, rng.integers(0, 4, size=25))
    write_policy(pol, tmp_path / f"p{suffix}")
    back = read_policy(tmp_path / f"p{suffix}")
    beliefs = rng.dirichlet(np.ones(6), size=500)
    np.testing.assert_array_equal(back.action(beliefs), pol.action(beliefs))
    np.testing.assert_array_equal(back.value(beliefs), pol.value(beliefs))
    # one belief at a time too (unbatched call)
    assert back.action(beliefs[0]) == pol.action(beliefs[0])
    assert back.value(beliefs[0]) == pol.value(beliefs[0])


def test_xml_text_is_appl_layout_with_shortest_repr_numbers():
    pol = AlphaVectorPolicy(np.array([[1.5, -2.25], [0.1, 1 / 3]]), np.array([2, 0]))
    assert policy_to_xml(pol, "tiger") == (
        '<?xml version="1.0" encoding="ISO-8859-1"?>\n'
        '<Policy version="0.1" type="value" model="tiger" xmlns="">\n'
        '<AlphaVector vectorLength="2" numObsValue="1" numVectors="2">\n'
        '<Vector action="2" obsValue="0">1.5 -2.25 </Vector>\n'
        '<Vector action="0" obsValue="0">0.1 0.3333333333333333 </Vector>\n'
        "</AlphaVector>\n"
        "</Policy>\n"
    )


def test_xml_numbers_are_repr_so_they_parse_back_exactly():
    pol = random_policy(6, 5, seed=3)
    root = ET.fromstring(policy_to_xml(pol, "m"))
    assert root.tag == "Policy" and root.attrib["model"] == "m"
    av = root.find("AlphaVector")
    assert av is not None
    assert (av.attrib["vectorLength"], av.attrib["numVectors"]) == ("5", "6")
    vectors = av.findall("Vector")
    assert [int(v.attrib["action"]) for v in vectors] == pol.actions.tolist()
    for v, alpha in zip(vectors, pol.alphas, strict=True):
        tokens = (v.text or "").split()
        assert tokens == [repr(float(x)) for x in alpha]
        assert bits(np.array([float(t) for t in tokens])) == bits(alpha)


def test_write_policy_names_the_xml_model_after_the_file_and_json_has_its_layout(tmp_path):
    pol = AlphaVectorPolicy(np.array([[0.5, -1.0, 2.0]]), np.array([1]))
    write_policy(pol, tmp_path / "hallway.policy")
    root = ET.parse(tmp_path / "hallway.policy").getroot()
    assert root.attrib["model"] == "hallway"
    write_policy(pol, tmp_path / "p.json")
    data = json.loads((tmp_path / "p.json").read_text())
    assert data == {"states": 3, "actions": [1], "alphas": [[0.5, -1.0, 2.0]]}
    write_policy(pol, tmp_path / "no_suffix")  # anything but .policy is JSON
    assert json.loads((tmp_path / "no_suffix").read_text()) == data


def test_reads_a_policy_as_appl_writes_it(tmp_path):
    # The layout of APPL's pomdpsol output (single quotes in the declaration, a trailing space).
    text = (
        "<?xml version='1.0' encoding='ISO-8859-1'?>\n"
        '<Policy version="0.1" type="value" model="Tiger.pomdp" xmlns="">\n'
        '<AlphaVector vectorLength="2" numObsValue="1" numVectors="3">\n'
        '<Vector action="0" obsValue="0">19.3711 19.3711 </Vector>\n'
        '<Vector action="1" obsValue="0">-81.5975 28.4025 </Vector>\n'
        '<Vector action="2" obsValue="0">28.4025 -81.5975 </Vector>\n'
        "</AlphaVector>\n"
        "</Policy>\n"
    )
    (tmp_path / "tiger.policy").write_text(text, encoding="latin-1")
    pol = read_policy(tmp_path / "tiger.policy")
    np.testing.assert_array_equal(
        pol.alphas, [[19.3711, 19.3711], [-81.5975, 28.4025], [28.4025, -81.5975]]
    )
    np.testing.assert_array_equal(pol.actions, [0, 1, 2])
    assert pol.action([0.5, 0.5]) == 0 and pol.action([0.05, 0.95]) == 1
    assert pol.value([0.0, 1.0]) == 28.4025


# ------------------------------------------------------------------------------ bad files
VEC = '<Vector action="0" obsValue="0">{}</Vector>'


def xml(*vectors: str, root: str = "Policy") -> str:
    body = "".join(vectors)
    return f'<?xml version="1.0"?>\n<{root}><AlphaVector>{body}</AlphaVector></{root}>\n'


BAD_FILES = [
    # (file name, content or None for "no such file", needle in the message)
    ("missing.policy", None, "cannot read"),
    ("missing.json", None, "cannot read"),
    ("truncated.policy", '<Policy><AlphaVector><Vector action="0">1 2', "invalid XML"),
    ("empty.policy", "", "invalid XML"),
    ("root.policy", xml(VEC.format("1 2"), root="Policies"), "<Policy>"),
    ("novectors.policy", xml(), "no <Vector> elements"),
    ("ragged.policy", xml(VEC.format("1 2"), VEC.format("3")), "ragged"),
    ("word.policy", xml(VEC.format("1 two")), "'two'"),
    ("nan.policy", xml(VEC.format("1 nan")), "NaN"),
    ("noaction.policy", xml('<Vector obsValue="0">1 2</Vector>'), "action"),
    ("wordaction.policy", xml('<Vector action="left">1 2</Vector>'), "'left'"),
    ("negaction.policy", xml('<Vector action="-1">1 2</Vector>'), "actions: must be >= 0"),
    ("truncated.json", '{"actions": [0], "alphas": [[1', "invalid JSON"),
    ("list.json", "[[1, 2]]", "JSON object"),
    ("nokey.json", '{"alphas": [[1, 2]]}', "'actions'"),
    ("ragged.json", '{"actions": [0, 1], "alphas": [[1, 2], [3]]}', "ragged"),
    ("word.json", '{"actions": [0], "alphas": [[1, "two"]]}', "'two'"),
    ("flat.json", '{"actions": [0], "alphas": [1, 2]}', "alphas"),
    ("count.json", '{"actions": [0, 1], "alphas": [[1, 2]]}', "actions: must have shape (1,)"),
    ("wordaction.json", '{"actions": ["left"], "alphas": [[1, 2]]}', "'left'"),
]


@pytest.mark.parametrize(("name", "content", "needle"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_file_is_a_one_line_parse_error_naming_the_file(tmp_path, name, content, needle):
    path = tmp_path / name
    if content is not None:
        path.write_text(content, encoding="utf-8")
    with pytest.raises(ParseError) as info:
        read_policy(path)
    msg = str(info.value)
    assert isinstance(info.value, ValidationError)
    assert msg.startswith(f"{path}: "), msg
    assert needle in msg.removeprefix(f"{path}: "), msg  # not just in the file name
    assert "\n" not in msg


def test_a_directory_is_not_a_policy(tmp_path):
    with pytest.raises(ParseError, match=r"cannot read"):
        read_policy(tmp_path)


# ------------------------------------------------------------------------------ fixed bugs
def test_model_name_with_xml_special_characters_round_trips(tmp_path):
    pol = AlphaVectorPolicy(np.array([[1.0, 2.0]]), np.array([0]))
    write_policy(pol, tmp_path / 'a&b<"c">.policy')
    np.testing.assert_array_equal(read_policy(tmp_path / 'a&b<"c">.policy').alphas, pol.alphas)


@pytest.mark.parametrize("name", ['a&b<"c">', "it's\n\ttabbed\r", "&amp; is not unescaped"])
def test_model_name_reads_back_exactly_from_the_xml(name):
    pol = AlphaVectorPolicy(np.array([[1.0, 2.0]]), np.array([0]))
    assert ET.fromstring(policy_to_xml(pol, name)).get("model") == name


def test_json_states_field_is_checked(tmp_path):
    (tmp_path / "p.json").write_text('{"states": 3, "actions": [0], "alphas": [[1, 2]]}')
    with pytest.raises(ParseError):
        read_policy(tmp_path / "p.json")


def test_fractional_action_is_refused(tmp_path):
    (tmp_path / "p.json").write_text('{"actions": [0.5], "alphas": [[1, 2]]}')
    with pytest.raises(ParseError):
        read_policy(tmp_path / "p.json")


def test_xml_declared_sizes_are_checked(tmp_path):
    text = (
        '<Policy><AlphaVector vectorLength="3" numObsValue="1" numVectors="2">'
        '<Vector action="0" obsValue="0">1 2</Vector></AlphaVector></Policy>'
    )
    (tmp_path / "p.policy").write_text(text)
    with pytest.raises(ParseError):
        read_policy(tmp_path / "p.policy")


def test_read_policy_is_capped(monkeypatch):
    from apomdp.policies import files as policy_file

    monkeypatch.setattr(policy_file, "MAX_POLICY_BYTES", 1 << 20)
    with pytest.raises(
        ParseError, match=r"/dev/zero: larger than the 1,048,576 bytes a policy may have"
    ):
        policy_file.read_policy("/dev/zero")
