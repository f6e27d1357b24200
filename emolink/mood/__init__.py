"""Mood statistics: where the room sits on the emotion map, computed from the participant table.

Pure numpy: regions of the map (``regions``), one summary of a table (``stats``), the mean over
time (``history``), alert rules (``alerts``) and the tracker that ties them together
(``tracker``). The drawing (``overview``) imports pyglet and is not imported here.
"""

from .alerts import AlertEvent, AlertMonitor, AlertRule, parse_rule
from .history import MeanHistory
from .regions import NEUTRAL_RADIUS, Regions
from .stats import DENSITY_BINS, MoodSummary, density_grid, summarise
from .tracker import MoodTracker

__all__ = [
    "DENSITY_BINS", "NEUTRAL_RADIUS", "AlertEvent", "AlertMonitor", "AlertRule", "MeanHistory",
    "MoodSummary", "MoodTracker", "Regions", "density_grid", "parse_rule", "summarise",
]
