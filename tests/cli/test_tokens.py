"""The bearer token from --token, --token-file or the environment, checked (issue 33, item 7)."""

from __future__ import annotations

import argparse

import httpx
import pytest

from apomdp.cli.main import main
from apomdp.cli.tokens import MAX_TOKEN, token_of
from apomdp.errors import ValidationError

ENV = ("APOMDP_TOKEN", "APOMDP_TOKEN_FILE")


@pytest.fixture(autouse=True)
def _no_token_in_env(monkeypatch):
    for name in ENV:
        monkeypatch.delenv(name, raising=False)


def _args(token=None, token_file=None):
    return argparse.Namespace(token=token, token_file=token_file)


def test_the_token_comes_from_the_first_source_that_gives_one(tmp_path, monkeypatch):
    f = tmp_path / "token"
    f.write_text("  from-file\t\r\nignored second line\n")
    g = tmp_path / "env-token"
    g.write_text("from-env-file")
    assert token_of(_args()) is None
    monkeypatch.setenv("APOMDP_TOKEN_FILE", str(g))
    assert token_of(_args()) == "from-env-file"
    monkeypatch.setenv("APOMDP_TOKEN", "from-env")
    assert token_of(_args()) == "from-env"
    assert token_of(_args(token_file=str(f))) == "from-file"
    assert token_of(_args(token="from-flag", token_file=str(f))) == "from-flag"


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"", "it is empty"),
        (b"\n\n", "it is empty"),
        (b"two words\n", "it has a space, a control or a non-ASCII character"),
        ("t\u00f6ken".encode(), "it has a space, a control or a non-ASCII character"),
        (b"x" * (MAX_TOKEN + 1), f"it has {MAX_TOKEN + 1} characters"),
    ],
)
def test_a_token_file_without_a_valid_token_is_refused_without_showing_it(tmp_path, content, why):
    f = tmp_path / "token"
    f.write_bytes(content)
    with pytest.raises(ValidationError) as e:
        token_of(_args(token_file=str(f)))
    assert e.value.field == "--token-file"
    assert e.value.message == (
        f"must be 1 to {MAX_TOKEN} visible ASCII characters (no spaces); {why}"
    )


def test_unreadable_token_files_and_bad_flags_are_one_line_errors(tmp_path, monkeypatch, capsys):
    with pytest.raises(ValidationError, match=r"^--token-file: file not found: .*nope$"):
        token_of(_args(token_file=str(tmp_path / "nope")))
    with pytest.raises(ValidationError, match=r"^--token-file: cannot read .*: "):
        token_of(_args(token_file=str(tmp_path)))
    (tmp_path / "bin").write_bytes(b"\xff\xfe\xfa")
    with pytest.raises(ValidationError, match=r"^--token-file: cannot read "):
        token_of(_args(token_file=str(tmp_path / "bin")))
    with pytest.raises(ValidationError, match=r"^--token: must be 1 to 4096 visible"):
        token_of(_args(token="a\nb"))
    monkeypatch.setenv("APOMDP_TOKEN", "has space")
    with pytest.raises(ValidationError, match=r"^\$APOMDP_TOKEN: must be 1 to 4096 visible"):
        token_of(_args())
    with pytest.raises(SystemExit) as exit_:
        main(["serve", "--token", "x", "--token-file", str(tmp_path / "t")])
    assert exit_.value.code == 2
    assert "not allowed with argument --token" in capsys.readouterr().err


def test_a_server_given_a_token_file_requires_that_token(tmp_path, launch):
    f = tmp_path / "token"
    f.write_text("s3cret-from-a-file\n")
    server = launch(tmp_path / "s.db", extra=("--token-file", str(f)))
    assert "s3cret" not in " ".join(server.proc.args)  # what ps would show
    with httpx.Client(base_url=server.url, timeout=10) as http:
        assert http.get("/v1/sessions").status_code == 401
        auth = {"Authorization": "Bearer s3cret-from-a-file"}
        assert http.get("/v1/sessions", headers=auth).json() == {"sessions": []}
