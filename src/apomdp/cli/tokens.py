"""The service's bearer token on the command line: ``--token``, ``--token-file`` or the
environment.

``--token T`` is visible to every user of the machine (``ps`` shows command lines), so a
token can also come from a file (``--token-file PATH``, its first line) or the environment
(``$APOMDP_TOKEN``, or ``$APOMDP_TOKEN_FILE`` naming the file). A token is 1 to 4096 visible
ASCII characters (no spaces): what an ``Authorization`` header can carry.
"""

from __future__ import annotations

import argparse
import os
import re

from apomdp.errors import ValidationError
from apomdp.formats.files import read_text_file

#: Environment variable holding the bearer token (when no option gives one).
TOKEN_ENV = "APOMDP_TOKEN"
#: Environment variable naming a file that holds it (when neither option nor $APOMDP_TOKEN does).
TOKEN_FILE_ENV = "APOMDP_TOKEN_FILE"
#: Longest token (characters).
MAX_TOKEN = 4096

_TOKEN = re.compile(rf"[\x21-\x7e]{{1,{MAX_TOKEN}}}")


def check_token(token: str, field: str) -> str:
    """``token`` if it can be a bearer token.

    Raises
    ------
    ValidationError
        Naming ``field``, saying what is wrong without showing the token.
    """
    if not _TOKEN.fullmatch(token):
        why = "is empty" if not token else f"has {len(token)} characters"
        if token and len(token) <= MAX_TOKEN:
            why = "has a space, a control or a non-ASCII character"
        raise ValidationError(
            field, f"must be 1 to {MAX_TOKEN} visible ASCII characters (no spaces); it {why}"
        )
    return token


def read_token_file(path: str, field: str) -> str:
    """The token on the first line of the file at ``path`` (surrounding white space dropped).

    Raises
    ------
    ValidationError
        Naming ``field``, if the file cannot be read or holds no valid token.
    """
    text = read_text_file(path, field, max_bytes=1 << 16)
    lines = text.splitlines()
    return check_token(lines[0].strip() if lines else "", field)


def token_of(args: argparse.Namespace) -> str | None:
    """The bearer token: ``--token``, ``--token-file``, ``$APOMDP_TOKEN``, then
    ``$APOMDP_TOKEN_FILE`` (``None``: none).

    Raises
    ------
    ValidationError
        Naming the option or variable whose token is not valid.
    """
    if getattr(args, "token", None):
        return check_token(args.token, "--token")
    if getattr(args, "token_file", None):
        return read_token_file(args.token_file, "--token-file")
    if os.environ.get(TOKEN_ENV):
        return check_token(os.environ[TOKEN_ENV], f"${TOKEN_ENV}")
    if os.environ.get(TOKEN_FILE_ENV):
        return read_token_file(os.environ[TOKEN_FILE_ENV], f"${TOKEN_FILE_ENV}")
    return None


def add_token_options(p: argparse.ArgumentParser, token_help: str) -> None:
    """``--token`` (with ``token_help``, to which the default is added) and ``--token-file``,
    one or the other."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--token", default=None, help=f"{token_help} (default: ${TOKEN_ENV})")
    group.add_argument(
        "--token-file",
        default=None,
        metavar="PATH",
        help="read the token from the first line of PATH instead (ps shows --token to every "
        f"user of the machine; default: ${TOKEN_FILE_ENV})",
    )
