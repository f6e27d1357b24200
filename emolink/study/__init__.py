"""A recognition study of the faces (issue 29, item 6): do people read the face as the feeling
that was sent?

``plan`` is pure: the trials a participant sees (the teaching faces and the midpoints between
them, each at each chosen size, in a seeded random order), the answer a page sends, checked, and
the CSV row it becomes. ``stats`` is pure numpy: the confusion matrix, accuracy per emotion with
Wilson 95 % intervals, the mean placement error, per size. ``server`` is the researcher's own
small HTTP server (asyncio) that serves the study page and appends answers to the researcher's
CSV file, nowhere else; ``report`` draws the statistics (matplotlib, the ``report`` extra).
"""
