"""Exclusive file locks: who holds them, and nothing stale after the holder is gone."""

from __future__ import annotations

import os

import pytest

from apomdp.formats import locks
from apomdp.formats.locks import LockHeld, command_line, hold


def test_a_held_lock_names_its_holder_and_is_free_again_once_released(tmp_path):
    path = tmp_path / "x.lock"
    lock = hold(path)
    assert path.read_text() == f"{os.getpid()} {command_line()}\n"
    with pytest.raises(LockHeld) as e:
        hold(path)
    assert e.value.holder == f"pid {os.getpid()}: {command_line()}"
    assert e.value.suffix() == f" ({e.value.holder})"
    lock.release()
    hold(path).release()


@pytest.mark.parametrize(
    ("content", "holder"),
    [
        (b"", ""),
        (b"garbage", ""),
        (b"\xff\xfe", ""),
        (b"42", "pid 42"),
        (b"42 apomdp serve --db s.db\n", "pid 42: apomdp serve --db s.db"),
        (b"42 evil\x1b]0;title\x07 name", "pid 42: evil?]0;title? name"),  # no raw escapes
    ],
)
def test_a_lock_file_of_any_content_gives_a_printable_holder(tmp_path, content, holder):
    path = tmp_path / "x.lock"
    lock = hold(path)
    path.write_bytes(content)
    with pytest.raises(LockHeld) as e:
        hold(path)
    assert e.value.holder == holder
    lock.release()


def test_the_command_line_is_bounded(monkeypatch):
    monkeypatch.setattr(locks.sys, "argv", ["/usr/bin/apomdp", "run", "x" * 500])
    monkeypatch.setattr(locks.sys.modules["__main__"], "__spec__", None, raising=False)
    line = command_line()
    assert line.startswith("apomdp run xxx") and line.endswith("...")
    assert len(line) == locks.MAX_COMMAND
