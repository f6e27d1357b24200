"""The hub: pure room logic (``room``) and its thin asyncio websockets shell (``server``)."""

from .room import Delta, Room, TickOutput
from .server import Hub, HubConfig

__all__ = ["Delta", "Hub", "HubConfig", "Room", "TickOutput"]
