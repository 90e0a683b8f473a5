"""Which ``Host`` names the service answers: the defence against DNS rebinding.

A web page on ``evil.test`` can make its own name resolve to ``127.0.0.1`` once the page is
loaded; the browser then sends the page's requests to the robot's loopback service as
same-origin requests, and reads the replies. Such a request still carries ``Host: evil.test``.
A service without a token therefore answers only requests whose ``Host`` is one of its own
names: ``localhost``, a loopback address (``127.0.0.1``, ``[::1]``, ...) and the names given with
``--allowed-host``. With a token the check is off unless names are given (a page cannot know
the token).
"""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Iterable

from apomdp.errors import ValidationError

#: The names a loopback service always answers.
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})

#: A DNS name (labels of letters, digits and hyphens, not starting or ending with a hyphen).
_LABEL = r"[a-z0-9]([a-z0-9-]{0,61}[a-z0-9])?"
_DNS_NAME = re.compile(rf"(?=.{{1,253}}\Z){_LABEL}(\.{_LABEL})*")
_PORT = re.compile(r"[0-9]{1,5}")


def _ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(text)
    except ValueError:
        return None


def host_name(header: bytes) -> str | None:
    """The name of a ``Host`` header value (``name``, ``name:port``, ``[v6]`` or ``[v6]:port``),
    lower-cased, without a trailing dot; ``None`` if it is not a well-formed host."""
    try:
        text = header.decode("ascii").strip().lower()
    except UnicodeDecodeError:
        return None
    if text.startswith("["):
        end = text.find("]")
        rest = text[end + 1 :]
        name = text[1:end] if end > 0 else ""
        ok = isinstance(_ip(name), ipaddress.IPv6Address) and (
            not rest or (rest[0] == ":" and _PORT.fullmatch(rest[1:]) is not None)
        )
        return name if ok else None
    name, colon, port = text.partition(":")
    if colon and _PORT.fullmatch(port) is None:
        return None
    name = name[:-1] if name.endswith(".") else name
    return name if _DNS_NAME.fullmatch(name) else None


def check_allowed_host(value: str, field: str = "--allowed-host") -> str:
    """An ``--allowed-host`` value as the guard compares it (lower case, an IPv6 address
    without brackets).

    Raises
    ------
    ValidationError
        Naming ``field``, for anything but a DNS name or an IP address.
    """
    text = value.strip().lower()
    if text.startswith("[") and text.endswith("]"):
        text = text[1:-1]
    text = text[:-1] if text.endswith(".") else text
    if _ip(text) is None and not _DNS_NAME.fullmatch(text):
        shown = repr(value) if len(value) <= 60 else repr(value[:57]) + "..."
        raise ValidationError(field, f"must be a host name or an IP address, got {shown}")
    return text


def allowed_hosts(token: str | None, names: Iterable[str] = ()) -> frozenset[str] | None:
    """The ``Host`` names a service answers: ``None`` (any) with a token and no names given;
    else :data:`LOOPBACK_NAMES` and ``names``."""
    given = frozenset(check_allowed_host(n) for n in names)
    if token and not given:
        return None
    return LOOPBACK_NAMES | given


def is_allowed(name: str | None, hosts: frozenset[str]) -> bool:
    """Whether a request for host ``name`` (from :func:`host_name`) is answered: one of
    ``hosts``, or any loopback address."""
    if name is None:
        return False
    if name in hosts:
        return True
    ip = _ip(name)
    return ip is not None and ip.is_loopback
