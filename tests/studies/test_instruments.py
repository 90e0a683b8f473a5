"""Questionnaires: study tables, Godspeed, scoring, Cronbach's alpha, CSV answer files."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.studies import instruments
from apomdp.studies.instruments import (
    BUILTIN_INSTRUMENTS,
    GODSPEED,
    AnswerRow,
    Instrument,
    cronbach_alpha,
    instrument_from_mapping,
    read_answers_csv,
    recode,
    score,
)

WHERE = "questionnaires.sus"

# A custom instrument: 3 scored items on 1..5, q2 reverse-coded, an attention check in no scale
SMALL = Instrument(
    name="small",
    items=("q1", "q2", "q3", "att"),
    scales=(("ease", ("q1", "q2")), ("fun", ("q3",))),
    reverse=frozenset({"q2"}),
    low=1,
    high=5,
)


def custom(**changes: Any) -> dict[str, Any]:
    """A valid custom table, with ``changes`` applied (``None`` removes a key)."""
    table: dict[str, Any] = {
        "items": ["q1", "q2", "q3", "att"],
        "scales": {"ease": ["q1", "q2"], "fun": ["q3"]},
        "reverse": ["q2"],
        "range": [1, 5],
    }
    table.update(changes)
    return {k: v for k, v in table.items() if v is not None}


def error_of(data: Any) -> ValidationError:
    with pytest.raises(ValidationError) as info:
        instrument_from_mapping(data, "sus", WHERE)
    return info.value


# --- Cronbach's alpha ---------------------------------------------------------------------------


def test_cronbach_alpha_by_hand() -> None:
    table = [[2, 3, 3], [4, 4, 5], [3, 3, 4], [5, 4, 5], [1, 2, 2]]
    # item 1: 2 4 3 5 1, mean 3,   squared deviations 1 1 0 4 4             = 10  -> var 2.5
    # item 2: 3 4 3 4 2, mean 3.2, squared deviations .04 .64 .04 .64 1.44  = 2.8 -> var 0.7
    # item 3: 3 5 4 5 2, mean 3.8, squared deviations .64 1.44 .04 1.44 3.24 = 6.8 -> var 1.7
    # sum of item variances = 4.9
    # totals: 8 13 10 14 5, mean 10, squared deviations 4 9 0 16 25 = 54 -> var 13.5
    # alpha = 3/2 * (1 - 4.9/13.5) = 1.5 * 8.6/13.5 = 12.9/13.5 = 43/45
    assert cronbach_alpha(np.array(table)) == pytest.approx(43 / 45, abs=1e-12)


def test_cronbach_alpha_more_hand_cases() -> None:
    # items 1 2 3 (var 1) and 2 2 3 (mean 7/3, squared deviations 1/9 1/9 4/9 -> var 1/3);
    # totals 3 4 6 (mean 13/3, squared deviations 16/9 1/9 25/9 -> var 7/3):
    # alpha = 2 * (1 - (4/3) / (7/3)) = 2 * 3/7 = 6/7
    assert cronbach_alpha([[1, 2], [2, 2], [3, 3]]) == pytest.approx(6 / 7, abs=1e-12)
    # opposed items: 1 2 3 and 3 1 2 -> totals 4 3 5 (var 1), item vars 1 + 1: 2 * (1 - 2) = -2
    assert cronbach_alpha([[1, 3], [2, 1], [3, 2]]) == pytest.approx(-2.0, abs=1e-12)


@pytest.mark.parametrize(
    "table",
    [
        [[1, 2, 3]],  # one respondent
        [[1], [2], [3]],  # one item
        [[1, 3], [2, 2], [3, 1]],  # totals 4 4 4: no variance
        np.empty((0, 3)),
    ],
)
def test_cronbach_alpha_nan(table: Any) -> None:
    assert math.isnan(cronbach_alpha(table))


@pytest.mark.parametrize("table", [[1, 2, 3], [[1, float("nan")], [2, 3]], [[1, 2], [3]]])
def test_cronbach_alpha_refuses_bad_tables(table: Any) -> None:
    with pytest.raises(ValidationError, match=r"^table: "):
        cronbach_alpha(table)


# --- Godspeed -----------------------------------------------------------------------------------


def test_godspeed_definition() -> None:
    assert BUILTIN_INSTRUMENTS == {"godspeed": GODSPEED}
    assert len(GODSPEED.items) == 24
    assert [(name, len(items)) for name, items in GODSPEED.scales] == [
        ("anthropomorphism", 5),
        ("animacy", 6),
        ("likeability", 5),
        ("perceived_intelligence", 5),
        ("perceived_safety", 3),
    ]
    assert GODSPEED.items[:6] == ("anth_1", "anth_2", "anth_3", "anth_4", "anth_5", "anim_1")
    assert GODSPEED.items[-3:] == ("safe_1", "safe_2", "safe_3")
    assert [item for _, items in GODSPEED.scales for item in items] == list(GODSPEED.items)
    assert GODSPEED.reverse == frozenset({"safe_3"})
    assert (GODSPEED.low, GODSPEED.high) == (1, 5)
    anchors = dict(GODSPEED.anchors)
    assert anchors["anth_1"] == "Fake - Natural"
    assert anchors["anim_6"] == "Apathetic - Responsive"
    assert anchors["safe_3"] == "Quiescent - Surprised"
    assert set(anchors) == set(GODSPEED.items)
    assert "Bartneck" in GODSPEED.source


def test_godspeed_scores_by_hand() -> None:
    raw = [1, 2, 3, 4, 5] + [5, 5, 4, 4, 3, 3] + [2] * 5 + [1, 3, 5, 3, 3] + [4, 5, 1]
    answers = dict(zip(GODSPEED.items, raw, strict=True))
    assert recode(GODSPEED, answers)["safe_3"] == 5  # 1 + 5 - 1
    assert recode(GODSPEED, answers)["safe_1"] == 4  # not reversed
    assert score(GODSPEED, answers) == {
        "anthropomorphism": 15 / 5,  # 1+2+3+4+5
        "animacy": 24 / 6,  # 5+5+4+4+3+3
        "likeability": 10 / 5,
        "perceived_intelligence": 15 / 5,  # 1+3+5+3+3
        "perceived_safety": 14 / 3,  # 4 + 5 + (6 - 1)
    }


def test_score_ignores_items_in_no_scale() -> None:
    answers = {"q1": 2, "q2": 2, "q3": 5, "att": 1}
    # ease: q1 = 2, q2 reversed on 1..5 -> 4: mean 3; fun: q3 = 5
    assert score(SMALL, answers) == {"ease": 3.0, "fun": 5.0}


# --- instrument_from_mapping --------------------------------------------------------------------


def test_custom_table_round_trips() -> None:
    data = custom(range=[0, 10], anchors={"q1": "Hard - Easy", "att": "Pick 3"}, per="session")
    got = instrument_from_mapping(data, "sus", WHERE)
    assert got == Instrument(
        name="sus",
        items=("q1", "q2", "q3", "att"),
        scales=(("ease", ("q1", "q2")), ("fun", ("q3",))),
        reverse=frozenset({"q2"}),
        low=0,
        high=10,
        anchors=(("q1", "Hard - Easy"), ("att", "Pick 3")),
    )
    assert recode(got, {"q2": 3})["q2"] == 7


def test_reverse_defaults_to_none() -> None:
    assert instrument_from_mapping(custom(reverse=None), "sus", WHERE).reverse == frozenset()


def test_builtin_takes_the_table_name() -> None:
    got = instrument_from_mapping({"instrument": "godspeed", "per": "participant"}, "gs", WHERE)
    assert got.name == "gs"
    assert got.items == GODSPEED.items
    assert got.scales == GODSPEED.scales
    assert got.reverse == GODSPEED.reverse


@pytest.mark.parametrize(
    ("data", "field", "message"),
    [
        (custom(rnage=[1, 5]), f"{WHERE}.rnage", "did you mean 'range'? allowed: anchors, "),
        (custom(range=[1]), f"{WHERE}.range", "must be two integers [low, high], got [1]"),
        (custom(range=[1, 2.5]), f"{WHERE}.range", "must be two integers"),
        (custom(range=[True, 5]), f"{WHERE}.range", "must be two integers"),
        (custom(range="1..5"), f"{WHERE}.range", "must be a list"),
        (custom(range=[5, 1]), f"{WHERE}.range", "low < high"),
        (custom(range=[3, 3]), f"{WHERE}.range", "got [3, 3]"),
        (custom(range=[-2000, 5]), f"{WHERE}.range", "-1000 <= low < high <= 1000"),
        (custom(range=None), f"{WHERE}.range", "missing (required unless 'instrument'"),
        (custom(items=["q1", "q2", "q3", "q1"]), f"{WHERE}.items", "item 'q1' is listed twice"),
        (custom(items=["q1", "q2", "3q", "att"]), f"{WHERE}.items", "must be an id: a letter"),
        (custom(items=[]), f"{WHERE}.items", "must list 1 to 500 item ids, got 0"),
        (custom(items=None), f"{WHERE}.items", "missing"),
        (
            custom(scales={"ease": ["q1", "q9"]}),
            f"{WHERE}.scales.ease",
            "unknown item 'q9' (items: q1, q2, q3, att)",
        ),
        (
            custom(scales={"ease": ["q1", "q2"], "fun": ["q2", "q3"]}),
            f"{WHERE}.scales.fun",
            "item 'q2' is already in scale 'ease'",
        ),
        (custom(scales={"ease": []}), f"{WHERE}.scales.ease", "at least one item"),
        (custom(scales={"ease": "q1"}), f"{WHERE}.scales.ease", "must be a list of item ids"),
        (custom(scales={}), f"{WHERE}.scales", "at least one scale"),
        (custom(scales=["q1"]), f"{WHERE}.scales", "must be a table"),
        (custom(scales={"1st": ["q1"]}), f"{WHERE}.scales.1st", "must be an id"),
        (custom(reverse=["q7"]), f"{WHERE}.reverse", "unknown item 'q7'"),
        (custom(reverse=["q1", "q1"]), f"{WHERE}.reverse", "listed twice"),
        (custom(anchors={"zz": "A - B"}), f"{WHERE}.anchors.zz", "is not an item"),
        (custom(anchors={"q1": ""}), f"{WHERE}.anchors.q1", "1 to 200 characters"),
        (
            {"instrument": "nope"},
            f"{WHERE}.instrument",
            "unknown built-in instrument 'nope' (choose from: godspeed)",
        ),
        (
            {"instrument": "godspeeed"},
            f"{WHERE}.instrument",
            "did you mean 'godspeed'? choose from: godspeed",
        ),
        ({"instrument": "godspeed", "items": ["a"]}, f"{WHERE}.items", "not allowed with"),
        ({"instrument": "godspeed", "range": [1, 7]}, f"{WHERE}.range", "only 'per' may be"),
        (["q1"], WHERE, "must be a table"),
    ],
)
def test_bad_tables_name_the_key(data: Any, field: str, message: str) -> None:
    err = error_of(data)
    assert err.field == field
    assert message in err.message
    assert str(err) == f"{field}: {err.message}"


def test_unknown_key_lists_the_allowed_keys() -> None:
    assert str(error_of(custom(colour="red"))) == (
        f"{WHERE}.colour: unknown key "
        "(allowed: anchors, instrument, items, per, range, reverse, scales)"
    )


def test_instrument_checks_its_invariants() -> None:
    with pytest.raises(ValidationError, match=r"^small\.reverse: unknown item 'zz'"):
        Instrument("small", ("q1", "q2"), (("s", ("q1",)),), frozenset({"zz"}), 1, 5)
    with pytest.raises(ValidationError, match=r"^small\.scales\.s: scale is defined twice"):
        Instrument("small", ("q1", "q2"), (("s", ("q1",)), ("s", ("q2",))), frozenset(), 1, 5)
    with pytest.raises(ValidationError, match=r"^small\.range: "):
        Instrument("small", ("q1",), (("s", ("q1",)),), frozenset(), 5, 1)
    with pytest.raises(ValidationError, match=r"^name: "):
        Instrument("", ("q1",), (("s", ("q1",)),), frozenset(), 1, 5)


# --- read_answers_csv ---------------------------------------------------------------------------

HEADER = "participant,q1,q2,q3,att\n"


def csv_error(text: str, per_session: bool = False) -> ValidationError:
    with pytest.raises(ValidationError) as info:
        read_answers_csv(text, SMALL, "ans.csv", per_session)
    return info.value


def test_reads_a_valid_file() -> None:
    text = (
        "\ufeffparticipant,note,q1,q2,#rater,q3,att,timestamp\r\n"
        "p01,first one,1,2,x,3,4,2024-05-01\r\n"
        "\r\n"
        ",,,,,,,\r\n"
        " P.02-b , , 5 ,4,,+3,1,\r\n"
    )
    assert read_answers_csv(text, SMALL, "ans.csv", per_session=False) == [
        AnswerRow("p01", 0, (("q1", 1), ("q2", 2), ("q3", 3), ("att", 4))),
        AnswerRow("P.02-b", 0, (("q1", 5), ("q2", 4), ("q3", 3), ("att", 1))),
    ]


def test_reads_per_session_answers() -> None:
    text = "order,participant,q1,q2,q3,att\n1,p1,1,1,1,1\n2,p1,2,2,2,2\n1,p2,3,3,3,3\n"
    rows = read_answers_csv(text, SMALL, "ans.csv", per_session=True)
    assert [(r.participant, r.position) for r in rows] == [("p1", 1), ("p1", 2), ("p2", 1)]
    assert rows[1].answers == (("q1", 2), ("q2", 2), ("q3", 2), ("att", 2))


@pytest.mark.parametrize(
    ("body", "field", "message"),
    [
        ("p1,1,x,3,4\n", "ans.csv:2.q2", "must be an integer in 1..5, got 'x'"),
        ("p1,1,2,7,4\n", "ans.csv:2.q3", "must be an integer in 1..5, got 7"),
        ("p1,1,2,0,4\n", "ans.csv:2.q3", "must be an integer in 1..5, got 0"),
        ("p1,1,4.0,3,4\n", "ans.csv:2.q2", "must be an integer in 1..5, got '4.0'"),
        ("p1,1,2,3, \n", "ans.csv:2.att", "missing answer (must be an integer in 1..5)"),
        ("p 1,1,2,3,4\n", "ans.csv:2.participant", "must be 1 to 24 characters"),
        (",1,2,3,4\n", "ans.csv:2.participant", "got '')"),
        ("_p,1,2,3,4\n", "ans.csv:2.participant", "a letter or digit, then"),
        ("p" * 25 + ",1,2,3,4\n", "ans.csv:2.participant", "1 to 24 characters"),
        ("p1,1,2,3\n", "ans.csv:2", "has 4 cells, the header has 5"),
        ("p1,1,2,3,4,5\n", "ans.csv:2", "has 6 cells, the header has 5"),
        (
            "p1,1,2,3,4\np2,1,1,1,1\n\np1,5,5,5,5\n",
            "ans.csv:5.participant",
            "'p1' answered twice (first on line 2)",
        ),
        ("p1,1,2,3,4\np2,1,1,1,9\n", "ans.csv:3.att", "got 9"),  # a later line: nothing back
        ('p1,1,2,"3\n",4\np2,1,1,1,9\n', "ans.csv:4.att", "got 9"),  # a quoted line break
    ],
)
def test_bad_rows_name_line_and_column(body: str, field: str, message: str) -> None:
    err = csv_error(HEADER + body)
    assert err.field == field
    assert message in err.message


def test_exact_messages() -> None:
    assert str(csv_error(HEADER + "p1,1,x,3,4\n")) == (
        "ans.csv:2.q2: must be an integer in 1..5, got 'x'"
    )
    assert str(csv_error("participant,q1,q2,att\np1,1,2,3\n")) == (
        "ans.csv: missing column 'q3' (every item of small is needed)"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no answers"),
        ("\ufeff\r\n\r\n", "no answers"),
        (HEADER, "no answers (the file has a header row only)"),
        (HEADER + "\n,,,,\n", "no answers"),
        ("participant,q1,q2,q3\np1,1,2,3\n", "missing column 'att'"),
        ("who,q1,q2,q3,att\np1,1,2,3,4\n", "unknown column 'who'"),
        ("q1,q2,q3,att\n1,2,3,4\n", "missing column 'participant'"),
        (HEADER.strip() + ",q99\np1,1,2,3,4,5\n", "unknown column 'q99' (instrument small has"),
        (HEADER.strip() + ",q1\np1,1,2,3,4,5\n", "column 'q1' appears twice"),
        (HEADER.strip() + ",\np1,1,2,3,4,\n", "column 6 of the header has no name"),
        ("order," + HEADER + "1,p1,1,2,3,4\n", "unexpected column 'order'"),
    ],
)
def test_bad_files_name_the_source(text: str, message: str) -> None:
    err = csv_error(text)
    assert err.field == "ans.csv"
    assert message in err.message


def test_unknown_column_message_is_short_for_a_long_instrument() -> None:
    header = "participant," + ",".join(GODSPEED.items) + ",anth_9"
    row = "p1," + ",".join(["3"] * 24) + ",3"
    with pytest.raises(ValidationError) as info:
        read_answers_csv(f"{header}\n{row}\n", GODSPEED, "gs.csv", per_session=False)
    message = info.value.message
    assert message.startswith(
        "unknown column 'anth_9' (did you mean 'anth_5'? instrument godspeed has items "
    )
    assert "anth_1, anth_2, anth_3, anth_4, anth_5, anim_1, anim_2, anim_3, ... (24 in all)" in (
        message
    )
    assert len(str(info.value)) < 300


def test_per_session_requires_order() -> None:
    err = csv_error(HEADER + "p1,1,2,3,4\n", per_session=True)
    assert str(err) == "ans.csv: missing column 'order' (small is answered after every session)"
    err = csv_error("order," + HEADER + "0,p1,1,2,3,4\n", per_session=True)
    assert err.field == "ans.csv:2.order"
    assert "must be an integer in 1..1000, got 0" in err.message
    err = csv_error("order," + HEADER + ",p1,1,2,3,4\n", per_session=True)
    assert err.message == "missing order (must be an integer in 1..1000)"
    err = csv_error("order," + HEADER + "1,p1,1,2,3,4\n1,p1,2,2,2,2\n", per_session=True)
    assert str(err) == "ans.csv:3.participant: 'p1' answered twice for order 1 (first on line 2)"


def test_row_cap(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(instruments, "MAX_ROWS", 3)
    rows = "".join(f"p{i},1,1,1,1\n" for i in range(3))
    assert len(read_answers_csv(HEADER + rows, SMALL, "ans.csv", per_session=False)) == 3
    assert str(csv_error(HEADER + rows + "p9,1,1,1,1\n")) == (
        "ans.csv: more than 3 rows of answers"
    )


def test_invalid_csv_is_refused() -> None:
    err = csv_error(HEADER + "p1,1,2,3,4\np2,1,2,3," + "4" * 200_000 + "\n")
    assert str(err) == "ans.csv:3: not valid CSV (field larger than field limit (131072))"
