"""Recordings of a room: MCAP files of the frames a viewer received, replay and reports.

``mcapio`` writes and reads the files (the ``mcap`` package, ``record`` extra); ``recorder`` joins a
room and records it; ``timeline`` rebuilds the room over time from a recording; ``replay`` plays
one into a room; ``report`` draws it with matplotlib (``report`` extra).
"""
