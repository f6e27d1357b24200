"""Receiving: the client library, the participant table and the grid viewer."""

from .client import Receiver
from .table import ParticipantTable

__all__ = ["ParticipantTable", "Receiver"]
