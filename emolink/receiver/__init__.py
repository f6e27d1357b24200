"""Receiving: the client library and participant table (renderer and viewer arrive beside)."""

from .client import Receiver
from .table import ParticipantTable

__all__ = ["ParticipantTable", "Receiver"]
