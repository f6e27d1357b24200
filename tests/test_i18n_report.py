"""The report in the class's language: `emolink report --lang ja` writes the picture, the HTML
and the CSV in Japanese (the regions in the paper's words), every character of the picture a
glyph of its fonts (matplotlib's missing-glyph warning made an error); Arabic too, right to left
in the HTML."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
import warnings
from pathlib import Path

from emolink.mood import AlertRule
from emolink.record.mcapio import read_recording
from emolink.record.report import report_data
from emolink.record.reportplot import render
from emolink.record.timeline import build_timeline

from .test_record_report import named

NAMES = ["Aiko", "山田 花子", "سارا أحمد", "Zoë"]
PAPER_JA = {"happy": "幸福", "surprise": "驚き", "anger": "怒り", "sadness": "悲しみ",
            "neutral": "無感情"}


def all_texts(fig: object) -> list[str]:
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))  # type: ignore
            if isinstance(t.get_text(), str)]


def test_a_japanese_report_has_every_glyph_and_no_english(tmp_path: Path) -> None:
    named(tmp_path / "7b.mcap", NAMES, room="7b")
    tl = build_timeline(read_recording(tmp_path / "7b.mcap"))
    data = report_data(tl, rules=(AlertRule("sadness", 0.2, 5.0),), lang="ja",
                       words={"ja": PAPER_JA})
    fig = render(data, tmp_path / "7b.png", "ルーム 7b")
    # The artists keep the fonts they were made with: drawn again with every warning an error,
    # a character no font of theirs has (a box) fails here.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ResourceWarning)   # another test's socket, collected
        fig.savefig(tmp_path / "again.png")   # type: ignore[attr-defined]
    texts = "\n".join(all_texts(fig))
    for word in ("悲しみ", "幸福", "時刻", "参加者", "領域ごとのルームの割合", "アラート: 悲しみ"):
        assert word in texts, word
    latin = set(re.findall(r"[A-Za-z]{2,}", texts)) - {"Aiko", "Zo"}
    assert latin == set(), latin

    r = subprocess.run([sys.executable, "-m", "emolink", "report", str(tmp_path / "7b.mcap"),
                        "--out", str(tmp_path / "7b.html"), "--alert", "sadness:0.2:5",
                        "--lang", "ja"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""                               # no glyph warning on the terminal
    assert r.stdout.startswith("4人、1.0分、アラート1件; "), r.stdout
    page = (tmp_path / "7b.html").read_text(encoding="utf-8")
    assert page.startswith("<!doctype html><html lang=ja dir=ltr>")
    assert "<h2>参加と退出</h2>" in page and "<th>悲しみ</th>" in page
    assert "悲しみが20%以上、5秒続いた（50%）: <bdi>Zoë</bdi>、<bdi>سارا أحمد</bdi>" in page
    words = re.sub(r"<[^>]*>|data:image/png;base64,[A-Za-z0-9+/=]+", " ", page)
    latin = set(re.findall(r"[A-Za-z]{2,}", words)) - {"Aiko", "Zo", "emolink"}
    assert latin == set(), latin
    with open(tmp_path / "7b.csv", encoding="utf-8-sig") as f:
        head = next(csv.reader(f))
    assert head[:3] == ["参加者", "記録された秒数", "幸福の秒数"], head


def test_an_arabic_report_reads_right_to_left_with_the_regions_in_arabic(tmp_path: Path) -> None:
    named(tmp_path / "r.mcap", NAMES)
    r = subprocess.run([sys.executable, "-m", "emolink", "report", str(tmp_path / "r.mcap"),
                        "--out", str(tmp_path / "r.html"), "--alert", "sadness:0.2:5",
                        "--lang", "ar"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert page.startswith("<!doctype html><html lang=ar dir=rtl>")
    assert "<th>حزن</th>" in page and "الانضمام والمغادرة" in page


def test_the_study_report_in_japanese_and_arabic(tmp_path: Path) -> None:
    """`emolink study report --lang ja`: the tables, the picture and its faces in the paper's
    Japanese words, every glyph drawn (a missing one is an error), no English left but the set's
    name, the sizes' px and Wilson's name; Arabic right to left."""
    from emolink.model import load_teaching
    from emolink.study.plan import NONE, Answer, make_plan
    from emolink.study.report import write_report

    ts = load_teaching("paper-v2")
    rows = [Answer("p", "paper-v2", t, t.stimulus.shown if t.stimulus.kind == "face" else NONE,
                   t.stimulus.point, 100) for t in make_plan(ts, [48, 256], 5)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", ResourceWarning)   # another test's socket, collected
        write_report(rows, ts, tmp_path / "ja.html", "ja")
    page = (tmp_path / "ja.html").read_text(encoding="utf-8")
    assert "<html lang=ja dir=ltr>" in page and "混同行列" in page
    assert all(w in page for w in PAPER_JA.values()) and "どれでもない" in page
    text = re.sub(r"<style>.*?</style>|<[^>]+>|data:image/png;base64,[^']+", " ", page)
    left = set(re.findall(r"[A-Za-z]{2,}", text)) - {"paper", "v2", "px", "Wilson"}
    assert not left, left
    assert (tmp_path / "ja.png").read_bytes()[:4] == b"\x89PNG"
    write_report(rows, ts, tmp_path / "ar.html", "ar")
    assert "<html lang=ar dir=rtl>" in (tmp_path / "ar.html").read_text(encoding="utf-8")
