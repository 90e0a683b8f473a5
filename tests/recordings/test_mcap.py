"""The MCAP writer: ROS 2 schemas, exact values, atomic output, one-line errors."""

import sys

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from apomdp.errors import MissingExtraError, ValidationError
from apomdp.recordings.mcap import (
    DECISION_MSG,
    FORMAT,
    MODEL_MSG,
    Decision,
    ModelSummary,
    Recording,
    write_recording,
)

REC = Recording(
    "s1",
    ("satisfaction", "volume"),
    (
        ModelSummary(1, 0, 0.0, 3.169925001442312, 1, 9, 3, 1e-3, (), 5_000_000_000),
        Decision(1, (2, 3), 1, "volume_up", -0.25, 3.169925001442312, 1, 5_000_000_000),
        Decision(2, (1, 1), 2, "volume_down", 1 / 3, 3.0, 1, 6_000_000_001),
        ModelSummary(
            2, 1, 0.9, 3.0, 2, 9, 3, 1e-3, ((1, 5, 0, 0.9), (2, 8, 8, 65536.5)), 6_000_000_001
        ),
    ),
    {"source": "test", "scenario": "reduced"},
)


def read(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = [
            (c.topic, s.name, m.log_time, m.publish_time, m.sequence, d)
            for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)
        ]
        schemas = {s.name: s.data.decode() for s in reader.get_summary().schemas.values()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return msgs, schemas, meta


def test_values_round_trip_exactly(tmp_path):
    out = tmp_path / "r.mcap"
    written = write_recording(REC, out)
    assert (written.decisions, written.models, written.session_id) == (2, 2, "s1")
    assert written.to_json()["bytes"] == out.stat().st_size
    msgs, schemas, meta = read(out)
    assert schemas == {
        "apomdp_msgs/msg/Decision": DECISION_MSG,
        "apomdp_msgs/msg/ModelSummary": MODEL_MSG,
    }
    assert meta == {
        "apomdp": {"format": FORMAT, "session_id": "s1", "source": "test", "scenario": "reduced"}
    }
    assert [(t, n, lt, pt, q) for t, n, lt, pt, q, _ in msgs] == [
        ("/apomdp/model", "apomdp_msgs/msg/ModelSummary", 5_000_000_000, 5_000_000_000, 1),
        ("/apomdp/decision", "apomdp_msgs/msg/Decision", 5_000_000_000, 5_000_000_000, 1),
        ("/apomdp/decision", "apomdp_msgs/msg/Decision", 6_000_000_001, 6_000_000_001, 2),
        ("/apomdp/model", "apomdp_msgs/msg/ModelSummary", 6_000_000_001, 6_000_000_001, 2),
    ]
    d = msgs[2][-1]
    assert (d.session_id, d.step, list(d.observation), d.variables) == (
        "s1", 2, [1, 1], ["satisfaction", "volume"],
    )  # fmt: skip
    assert (d.action, d.action_name, d.reward, d.mean_entropy, d.policy_version) == (
        2, "volume_down", 1 / 3, 3.0, 1,
    )  # fmt: skip
    m = msgs[3][-1]
    assert (m.step, m.samples, m.effective_samples, m.mean_entropy, m.policy_version) == (
        2, 1, 0.9, 3.0, 2,
    )  # fmt: skip
    assert (m.n_states, m.n_actions, m.prior) == (9, 3, 1e-3)
    assert list(m.cell_action) == [1, 2] and list(m.cell_state) == [5, 8]
    assert list(m.cell_next_state) == [0, 8] and list(m.cell_count) == [0.9, 65536.5]
    empty = msgs[0][-1]
    assert list(empty.cell_action) == list(empty.cell_count) == []


def test_the_output_is_replaced_atomically(tmp_path):
    out = tmp_path / "r.mcap"
    out.write_bytes(b"old")
    write_recording(REC, out)
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.mcap"]  # no temporary left


def test_bad_output_paths_are_refused_before_any_work(tmp_path):
    bad = Recording("s", ("a",), (Decision(1, (1,), 70_000, "x", 0.0, 0.0, 1, 0),))
    with pytest.raises(ValidationError) as info:
        write_recording(bad, tmp_path, "--out")  # the path is checked first
    assert str(info.value) == f"--out: {tmp_path} is a folder, expected a file name"
    with pytest.raises(ValidationError) as info:
        write_recording(bad, tmp_path / "no" / "r.mcap", "--out")
    assert str(info.value) == (
        f"--out: cannot write {tmp_path / 'no' / 'r.mcap'}: the folder {tmp_path / 'no'} "
        "does not exist"
    )
    with pytest.raises(ValidationError) as info:
        write_recording(bad, tmp_path / "r.mcap")
    assert str(info.value) == "messages[0].action: must be an integer in 0..65535, got 70000"
    assert list(tmp_path.iterdir()) == []


def test_an_observation_of_the_wrong_length_names_the_message(tmp_path):
    bad = Recording("s", ("a", "b"), (Decision(1, (1,), 0, "x", 0.0, 0.0, 1, 0),))
    with pytest.raises(ValidationError) as info:
        write_recording(bad, tmp_path / "r.mcap")
    assert str(info.value) == "messages[0].observation: has 1 levels for 2 variables"


@pytest.mark.parametrize(
    ("hidden", "name"),
    [(("mcap_ros2", "mcap_ros2.writer"), "mcap-ros2-support"), (("mcap", "mcap.writer"), "mcap")],
)
def test_a_missing_extra_is_a_clear_error(tmp_path, monkeypatch, hidden, name):
    for module in hidden:
        monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(MissingExtraError) as info:
        write_recording(REC, tmp_path / "r.mcap")
    assert str(info.value) == (
        f"writing MCAP recordings needs {name}, which is not installed: pip install 'apomdp[robot]'"
    )
    assert not (tmp_path / "r.mcap").exists()


def test_importing_the_writer_loads_no_mcap():
    import subprocess

    code = (
        "import sys, apomdp.recordings.mcap, apomdp.recordings.trials\n"
        "import apomdp.recordings.sessions, apomdp.cli.export_cmds\n"
        "assert not any(m.split('.')[0] in ('mcap', 'mcap_ros2') for m in sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
