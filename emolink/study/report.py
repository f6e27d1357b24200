"""The study's report: an HTML page (the tables) and a PNG of the confusion matrices, one per
size (matplotlib, the ``report`` extra), in the researcher's language (``--lang``, else the
locale). Reads the researcher's CSV and nothing else."""

from __future__ import annotations

import base64
import csv
import html
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..i18n import Translator, translator
from ..model.teaching import TeachingSet
from .plan import COLUMNS, NONE, Answer, StudyError, answer_from_row, words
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


class Words:
    """The report's words in one language: its messages, numbers, and the set's faces' words
    (the set's own names where it has none in that language)."""

    def __init__(self, ts: TeachingSet, lang: str | None = None) -> None:
        self.t: Translator = translator(lang)
        self.ts = ts

    def word(self, label: str) -> str:
        """A face's label, or "none of these", as this language says it."""
        return self.t("study.none") if label == NONE else self.t.label(self.ts.words, label)

    def size(self, s: SizeStats) -> str:
        return self.t("study.report.all_sizes") if s.size is None else f"{s.size} px"

    def pct(self, v: float) -> str:
        return "-" if math.isnan(v) else self.t.percent(v)

    def err(self, v: float) -> str:
        return "-" if math.isnan(v) else self.t.number(v, 2)


def draw(stats: Sequence[SizeStats], png: str | Path, w: Words) -> None:
    """The confusion matrix of each size (rows: the face shown; columns: the word picked),
    shaded by the share of the row, with the counts written in."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from ..record.reportplot import font_families

    t = w.t
    picked = [w.word(x) for x in stats[0].words]
    shown = [w.word(x) for x in stats[0].labels]
    texts = [*picked, *shown, t("study.report.picked"), t("study.report.shown"),
             *(t("study.report.right_of", size=w.size(s), right=0, total=0) for s in stats)]
    n = len(stats)
    with matplotlib.rc_context({"font.family": font_families(texts)}):
        fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 0.6, 4.4), squeeze=False)
        for ax, s in zip(axes[0], stats, strict=True):
            rows = np.maximum(s.confusion.sum(axis=1, keepdims=True), 1)
            ax.imshow(s.confusion / rows, cmap="Blues", vmin=0, vmax=1)
            for (i, j), c in np.ndenumerate(s.confusion):
                share = c / rows[i, 0]
                ax.text(j, i, str(c), ha="center", va="center",
                        color="white" if share > 0.6 else "black", fontsize=9)
            ax.set_xticks(range(len(s.words)), picked, rotation=45, ha="right")
            ax.set_yticks(range(len(s.labels)), shown)
            right, total = s.overall
            ax.set_title(t("study.report.right_of", size=w.size(s), right=right, total=total),
                         loc="left", fontsize=10)
            ax.set_xlabel(t("study.report.picked"))
        axes[0][0].set_ylabel(t("study.report.shown"))
        fig.tight_layout()
        fig.savefig(png, dpi=110)
    plt.close(fig)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], caption: str) -> str:
    th = "".join(f"<th scope=col>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr><th scope=row>" + html.escape(r[0]) + "</th>"
                   + "".join(f"<td>{html.escape(c)}</td>" for c in r[1:]) + "</tr>"
                   for r in rows)
    return f"<table><caption>{html.escape(caption)}</caption><tr>{th}</tr>{body}</table>"


def size_section(s: SizeStats, w: Words) -> str:
    t, name = w.t, w.size(s)
    picked = [w.word(x) for x in s.words]
    conf = _table([t("study.report.shown_picked"), *picked],
                  [[w.word(lb), *(t.number(int(c)) for c in s.confusion[i])]
                   for i, lb in enumerate(s.labels)], t("study.report.confusion", size=name))
    acc = _table([t("study.report.emotion"), t("study.report.right"), t("study.report.times"),
                  t("study.report.accuracy"), t("study.report.interval")],
                 [[w.word(lb), t.number(int(s.correct[i])), t.number(int(s.shown[i])),
                   w.pct(s.accuracy[i]), "-" if s.shown[i] == 0 else
                   t("study.report.from_to", lo=w.pct(s.lo[i]), hi=w.pct(s.hi[i]))]
                  for i, lb in enumerate(s.labels)], t("study.report.accuracy_of", size=name))
    between = _table([t("study.report.between"), *picked],
                     [["+".join(w.word(x) for x in b.split("+")),
                       *(t.number(int(c)) for c in s.between_words[i])]
                      for i, b in enumerate(s.between)], t("study.report.between_of", size=name))
    right, total = s.overall
    summary = t("study.report.size_summary", answers=s.answers, right=right, total=total,
                faces=w.err(s.error_faces), between=w.err(s.error_between),
                all=w.err(s.error_all))
    return (f"<section><h2>{html.escape(name)}</h2><p>{html.escape(summary)}</p>{conf}{acc}"
            f"{between if s.between else ''}</section>")


CSS = ("body{font:15px/1.4 system-ui,sans-serif;max-width:60em;margin:1em auto;padding:0 1em}"
       "table{border-collapse:collapse;margin:.8em 0}caption{text-align:start;font-weight:600}"
       "td,th{border:1px solid #999;padding:2px 8px;text-align:end}"
       "th[scope=row]{text-align:start}img{max-width:100%}")


def write_report(answers: Sequence[Answer], ts: TeachingSet, out: str | Path,
                 lang: str | None = None) -> Path:
    """The HTML report at ``out`` and its PNG beside it (``out`` with ``.png``), in ``lang``
    (None: the locale's language); returns the PNG's path."""
    if not answers:
        raise StudyError("the answers file has no answers yet")
    stats = study_stats(answers, ts.labels, words(ts))
    w = Words(ts, lang)
    t = w.t
    out = Path(out)
    png = out.with_suffix(".png")
    draw(stats, png, w)
    img = base64.b64encode(png.read_bytes()).decode()
    people = len({a.participant for a in answers})
    title = t("study.report.title", set=ts.name)
    note = w.t.fallback_note(ts.words, ts.name)
    intro = t.n("study.report.people", people, answers=t.number(len(answers)))
    page = (f"<!doctype html><html lang={t.lang} dir={t.dir}><meta charset=utf-8>"
            f"<title>{html.escape(title)}</title><style>{CSS}</style>"
            f"<h1>{html.escape(title)}</h1><p>{html.escape(intro)} "
            f"{html.escape(t('study.report.method'))}</p>"
            + (f"<p>{html.escape(note)}</p>" if note else "")
            + f"<img src='data:image/png;base64,{img}' alt='{html.escape(t('study.report.alt'))}'>"
            + "".join(size_section(s, w) for s in stats) + "</html>\n")
    out.write_text(page, encoding="utf-8")
    return png
