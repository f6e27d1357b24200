"""The browser client: a static web app the hub serves on its own port, and the pure path ->
response mapping that serves it (``static``). ``serve_static`` adapts it to websockets."""

from .hook import serve_static
from .static import StaticResponse, respond

__all__ = ["StaticResponse", "respond", "serve_static"]
