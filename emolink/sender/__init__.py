"""Sending: the client library, the CLI sender's motions (and the emotion-map window)."""

from ..reconnect import backoff_delays
from .client import DEFAULT_RATE_HZ, Sender

__all__ = ["DEFAULT_RATE_HZ", "Sender", "backoff_delays"]
