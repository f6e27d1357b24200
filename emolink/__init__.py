"""emolink: low-bandwidth avatars driven by a point on an emotion map."""

__version__ = "0.1.0"
