"""Every test that draws uses pyglet headless (EGL, no display)."""

import pyglet

pyglet.options["headless"] = True
pyglet.options["shadow_window"] = False

from .redis_cluster import redis_cluster  # noqa: E402,F401  (Redis Cluster tests)
from .redis_server import redis_server  # noqa: E402,F401  (the fixture of the cluster tests)
