"""Every test that draws uses pyglet headless (EGL, no display)."""

import pyglet

pyglet.options["headless"] = True
pyglet.options["shadow_window"] = False
