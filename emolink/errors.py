"""The one exception hierarchy of emolink.

    EmolinkError                 base of everything emolink raises on purpose
    ├── LocalError               our own code built something the protocol refuses: a bug
    ├── ModelError               a teaching set or weights file is unusable
    │   ├── TeachingSetError     a teaching file is malformed (names the field)
    │   └── WeightsError         a weights file is malformed or of the wrong shape
    └── WireError                an error a peer may be told, as its numeric ``code``
        ├── ProtocolError        a peer sent bytes that break protocol.md
        ├── AuthError            a peer is not allowed to do what it asked
        └── LimitError           a named limit was exceeded

Only a ``WireError`` (``ProtocolError``, ``AuthError``, ``LimitError``) ever reaches a peer, and
then only as its numeric ``code`` and a fixed short text: never the text of an unexpected
exception, which is ours (INTERNAL, logged with its traceback). ``LocalError`` is how our code
says "ours" where a message it built was refused by the codec's checks (h11's
LocalProtocolError): it is never a ``WireError``, so no peer is blamed for it.
"""

from __future__ import annotations


class EmolinkError(Exception):
    """Base class of all deliberate emolink errors."""


class LocalError(EmolinkError):
    """Our own code built a message the protocol refuses (a bug): INTERNAL to the peer."""


class ModelError(EmolinkError):
    """A teaching set, weights file or model input is unusable."""


class TeachingSetError(ModelError):
    """A teaching file is malformed; the message names the offending field."""


class WeightsError(ModelError):
    """A weights file is malformed, truncated or of an unsupported shape."""


class WireError(EmolinkError):
    """An error that may be reported to a peer as a numeric code (see protocol.md)."""

    code: int = 1

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        if code is not None:
            self.code = code


class ProtocolError(WireError):
    """A peer sent something that protocol.md does not allow."""


class AuthError(WireError):
    """A peer is not allowed to do what it asked."""


class LimitError(WireError):
    """A named limit was exceeded."""
