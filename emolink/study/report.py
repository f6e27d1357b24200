"""The study's report: an HTML page (the tables) and a PNG of the confusion matrices, one per
size (matplotlib, the ``report`` extra). Reads the researcher's CSV and nothing else."""

from __future__ import annotations

import base64
import csv
import html
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..model.teaching import TeachingSet
from .plan import COLUMNS, Answer, StudyError, answer_from_row, words
from .stats import SizeStats, study_stats


def read_answers(path: str | Path) -> list[Answer]:
    """Every row of a study's CSV; StudyError naming the line of the first bad one."""
    try:
        with Path(path).open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != COLUMNS:
                raise StudyError(f"{path}: not a study's answers file (its header differs)")
            out = []
            for row in reader:
                try:
                    out.append(answer_from_row(row))
                except StudyError as exc:
                    raise StudyError(f"{path}, line {reader.line_num}: {exc}") from None
    except OSError as exc:
        raise StudyError(f"{path}: cannot read ({exc.strerror})") from None
    return out


def size_name(s: SizeStats) -> str:
    return "all sizes" if s.size is None else f"{s.size} px"


def _pct(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.0%}"


def _err(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.2f}"


def draw(stats: Sequence[SizeStats], png: str | Path) -> None:
    """The confusion matrix of each size (rows: the face shown; columns: the word picked),
    shaded by the share of the row, with the counts written in."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    n = len(stats)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 0.6, 4.4), squeeze=False)
    for ax, s in zip(axes[0], stats, strict=True):
        rows = np.maximum(s.confusion.sum(axis=1, keepdims=True), 1)
        ax.imshow(s.confusion / rows, cmap="Blues", vmin=0, vmax=1)
        for (i, j), c in np.ndenumerate(s.confusion):
            share = c / rows[i, 0]
            ax.text(j, i, str(c), ha="center", va="center",
                    color="white" if share > 0.6 else "black", fontsize=9)
        ax.set_xticks(range(len(s.words)), [w.replace(" of these", "") for w in s.words],
                      rotation=45, ha="right")
        ax.set_yticks(range(len(s.labels)), s.labels)
        right, total = s.overall
        ax.set_title(f"{size_name(s)}: {right} of {total} right", loc="left", fontsize=10)
        ax.set_xlabel("word picked")
    axes[0][0].set_ylabel("face shown")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], caption: str) -> str:
    th = "".join(f"<th scope=col>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr><th scope=row>" + html.escape(r[0]) + "</th>"
                   + "".join(f"<td>{html.escape(c)}</td>" for c in r[1:]) + "</tr>"
                   for r in rows)
    return f"<table><caption>{html.escape(caption)}</caption><tr>{th}</tr>{body}</table>"


def size_section(s: SizeStats) -> str:
    name = size_name(s)
    conf = _table(["shown \\ picked", *s.words],
                  [[lb, *(str(c) for c in s.confusion[i])] for i, lb in enumerate(s.labels)],
                  f"Confusion matrix, {name}")
    acc = _table(["emotion", "right", "shown", "accuracy", "95 % interval (Wilson)"],
                 [[lb, str(s.correct[i]), str(s.shown[i]), _pct(s.accuracy[i]),
                   "-" if s.shown[i] == 0 else f"{s.lo[i]:.0%} to {s.hi[i]:.0%}"]
                  for i, lb in enumerate(s.labels)], f"Accuracy per emotion, {name}")
    between = _table(["between", *s.words],
                     [[b, *(str(c) for c in s.between_words[i])]
                      for i, b in enumerate(s.between)], f"Words picked between faces, {name}")
    right, total = s.overall
    return (f"<section><h2>{html.escape(name)}</h2><p>{s.answers} answers; teaching faces "
            f"{right} of {total} right. Mean placement error (map units, the map is 2 wide): "
            f"teaching faces {_err(s.error_faces)}, between {_err(s.error_between)}, all "
            f"{_err(s.error_all)}.</p>{conf}{acc}{between if s.between else ''}</section>")


CSS = ("body{font:15px/1.4 system-ui,sans-serif;max-width:60em;margin:1em auto;padding:0 1em}"
       "table{border-collapse:collapse;margin:.8em 0}caption{text-align:left;font-weight:600}"
       "td,th{border:1px solid #999;padding:2px 8px;text-align:right}"
       "th[scope=row]{text-align:left}img{max-width:100%}")


def write_report(answers: Sequence[Answer], ts: TeachingSet, out: str | Path) -> Path:
    """The HTML report at ``out`` and its PNG beside it (``out`` with ``.png``); returns the
    PNG's path."""
    if not answers:
        raise StudyError("the answers file has no answers yet")
    stats = study_stats(answers, ts.labels, words(ts))
    out = Path(out)
    png = out.with_suffix(".png")
    draw(stats, png)
    img = base64.b64encode(png.read_bytes()).decode()
    people = len({a.participant for a in answers})
    title = f"Recognition study: {ts.name}"
    page = (f"<!doctype html><html lang=en><meta charset=utf-8><title>{html.escape(title)}"
            f"</title><style>{CSS}</style><h1>{html.escape(title)}</h1>"
            f"<p>{people} participant{'s' if people != 1 else ''}, {len(answers)} answers. "
            f"Each saw the teaching faces and the faces halfway between them, at each size, in "
            f"a random order, picked a word (or &ldquo;none of these&rdquo;), then placed the "
            f"face on the map.</p><img src='data:image/png;base64,{img}' alt='the confusion "
            f"matrix at each size: rows the face shown, columns the word picked'>"
            + "".join(size_section(s) for s in stats) + "</html>\n")
    out.write_text(page, encoding="utf-8")
    return png
