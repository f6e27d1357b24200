"""The hub: pure room logic (``room``) and its thin asyncio websockets shell (``server``)."""

from .config import HubConfig
from .room import Delta, Room, TickOutput
from .server import Hub

__all__ = ["Delta", "Hub", "HubConfig", "Room", "TickOutput"]
