"""An output folder replaces or removes only what apomdp wrote there (issue 33, item 6)."""

from __future__ import annotations

import json

import pytest

from apomdp.errors import ValidationError
from apomdp.formats.files import check_not_input
from apomdp.formats.owned import RECORD, OwnedFolder


def test_only_recorded_unchanged_files_are_replaced_or_removed(tmp_path):
    root = tmp_path / "out"
    folder = OwnedFolder(root, "--out")
    ours, theirs = root / "index.html", root / "mine.html"
    folder.write(ours, b"v1")
    folder.write(ours, b"v2")  # ours, unchanged since: replaced
    assert ours.read_bytes() == b"v2"
    theirs.write_bytes(b"user's")
    with pytest.raises(ValidationError) as e:
        folder.write(theirs, b"apomdp's")
    assert e.value.field == "--out" and "mine.html exists and was not written by apomdp" in str(e)
    assert theirs.read_bytes() == b"user's"
    assert not folder.remove(theirs) and theirs.exists()
    ours.write_bytes(b"edited by the user")  # changed since: no longer ours
    again = OwnedFolder(root, "--out")
    with pytest.raises(ValidationError, match="was changed since"):
        again.check([ours])
    assert not again.remove(ours) and ours.read_bytes() == b"edited by the user"
    OwnedFolder(root, "--out", force=True).write(ours, b"forced")
    assert ours.read_bytes() == b"forced"
    record = json.loads((root / RECORD).read_text())
    assert sorted(record) == ["index.html"]
    assert OwnedFolder(root, "--out").remove(ours) and not ours.exists()


def test_adopted_files_count_as_written_only_without_a_record(tmp_path):
    (tmp_path / "index.html").write_text("legacy report")
    folder = OwnedFolder(tmp_path, "--out", adopt=["index.html", "missing.csv"])
    folder.check([tmp_path / "index.html", tmp_path / "missing.csv"])
    folder.claim()
    (tmp_path / "later.html").write_text("the user's")
    later = OwnedFolder(tmp_path, "--out", adopt=["later.html"])  # a record exists now
    with pytest.raises(ValidationError, match=r"later\.html exists"):
        later.check([tmp_path / "later.html"])


def test_an_output_is_never_one_of_the_inputs(tmp_path):
    db = tmp_path / "s.db"
    db.write_bytes(b"database")
    (tmp_path / "link").symlink_to(db)
    for out in (db, tmp_path / "link", tmp_path / "sub" / ".." / "s.db"):
        with pytest.raises(ValidationError, match=r"^--out: .* is the input --db; write"):
            check_not_input(out, "--out", {"--db": db})
    results = tmp_path / "results"
    (results / "data").mkdir(parents=True)
    (results / "manifest.json").write_text("{}")
    with pytest.raises(ValidationError, match="is a file of the input SOURCE"):
        check_not_input(results / "manifest.json", "--out", {"SOURCE": results})
    check_not_input(results / "new.mcap", "--out", {"SOURCE": results, "--db": None})
    check_not_input(tmp_path / "other.db", "--out", {"--db": db})
