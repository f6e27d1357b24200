"""The report of a recording: its data shows the known shares, alerts and times; it renders."""

from __future__ import annotations

import csv
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from emolink.model import EmotionModel
from emolink.mood import AlertRule
from emolink.protocol import Frame, ModelMsg, Welcome, dequantise, quantise
from emolink.record.mcapio import RecordingWriter, read_recording
from emolink.record.report import head_count, report_data, write_html
from emolink.record.reportplot import render
from emolink.record.synth import MoodTurn, synth_recording
from emolink.record.timeline import build_timeline

ROOT = Path(__file__).resolve().parent.parent
MODEL = EmotionModel.builtin()
T0 = 1_700_000_000 * 10**9
SAD, HAPPY = quantise((-0.8, -0.8)), quantise((0.7, 0.6))


def constructed(path: Path) -> None:
    """10 participants for 60 s: 3 sad and 7 happy for 30 s, then all 10 happy."""
    w = RecordingWriter(path, {"room": "made"})
    w.add(Welcome(7, 0, MODEL.id, 2, 20.0, 12.0).serialize(), T0)
    w.add(ModelMsg(MODEL.id, MODEL.data).serialize(), T0)
    names = tuple((i + 1, f"kid {i}") for i in range(10))
    w.add(Frame(0, 1, b"", names, (), (), 1).serialize(), T0)
    for s in range(61):
        pts = b"".join((i + 1).to_bytes(2, "big") + (SAD if i < 3 and s < 30 else HAPPY)
                       for i in range(10))
        w.add(Frame(s + 1, 0, pts, (), (), (), 1).serialize(), T0 + s * 10**9)
    w.close()


def test_report_data_shows_the_known_shares_alerts_and_times(tmp_path: Path) -> None:
    path = tmp_path / "made.mcap"
    constructed(path)
    tl = build_timeline(read_recording(path))
    data = report_data(tl, rules=(AlertRule("sadness", 0.2, 10.0),))
    sad, happy = data.labels.index("sadness"), data.labels.index("happy")
    assert len(data.t) == 61 and data.t[0] == 0 and data.t[-1] == 60
    np.testing.assert_allclose(data.shares[:30, sad], 0.3)
    np.testing.assert_allclose(data.shares[:30, happy], 0.7)
    np.testing.assert_allclose(data.shares[30:, happy], 1.0)
    assert (data.active == 10).all()
    np.testing.assert_allclose(data.mean[0], 0.3 * dequantise(SAD) + 0.7 * dequantise(HAPPY),
                               atol=1e-5)
    assert [(e.t, e.since) for e in data.alerts] == [(10.0, 0.0)]
    # Kids 0-2 were sad for 30 s and happy for 30 s; the others happy throughout (60 s).
    np.testing.assert_allclose(data.time_in_region[:3, sad], 30.0)
    np.testing.assert_allclose(data.time_in_region[:3, happy], 30.0)
    np.testing.assert_allclose(data.time_in_region[3:, happy], 60.0)
    assert data.time_in_region.sum() == pytest.approx(600.0)
    # The drawing shows the same: the mean line's data, and the sadness band 70..100 % early on.
    fig = render(data, tmp_path / "r.png", "made")
    ax_mean, ax_share = fig.axes[0], fig.axes[1]
    np.testing.assert_allclose(ax_mean.lines[0].get_ydata(), data.mean[:, 0])
    band = ax_share.collections[sad].get_paths()[0].vertices
    x0 = ax_share.get_xlim()[0]                         # matplotlib dates: days
    band[:, 0] = (band[:, 0] - x0) * 86400              # seconds since the start
    early = band[band[:, 0] < 24]
    assert set(np.round(early[:, 1], 6)) == {70.0, 100.0}
    late = band[band[:, 0] > 36]
    assert np.allclose(late[:, 1], 100.0)               # no sadness after 30 s: a zero band
    from matplotlib.dates import date2num
    alert_x = [(float(date2num(ln.get_xdata()[0])) - x0) * 86400 for ln in ax_share.lines]
    assert any(abs(v - 10.0) < 1e-3 for v in alert_x), alert_x      # the alert at 10 s
    img = np.asarray(Image.open(tmp_path / "r.png").convert("RGB"))
    assert img.shape[1:] == (1100, 3) and 600 < img.shape[0] < 1000 and img.std() > 20
    write_html(data, tmp_path / "r.png", tmp_path / "r.html", "made")
    page = (tmp_path / "r.html").read_text()
    assert "kid 9" in page and "data:image/png;base64," in page
    anon = report_data(tl, anonymise=True)
    assert anon.names == [f"P{i:03d}" for i in range(1, 11)]


def test_report_command_on_a_synthetic_class_writes_the_readme_picture(tmp_path: Path) -> None:
    path = tmp_path / "class.mcap"
    synth_recording(path, 30, 600, turn=MoodTurn(240.0, 360.0, 0.45), seed=3)
    out = subprocess.run([sys.executable, "-m", "emolink", "report", str(path), "--out",
                          str(tmp_path / "report.html"), "--alert", "sadness:0.2:30"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "30 participants, 10.0 min" in out.stdout
    tl = build_timeline(read_recording(path))
    data = report_data(tl, rules=(AlertRule("sadness", 0.2, 30.0),))
    sad = data.labels.index("sadness")
    turn = (data.t > 280) & (data.t < 360)
    calm = data.t < 200
    assert data.shares[turn, sad].mean() > 0.3 > data.shares[calm, sad].mean()
    assert any(250 < e.t < 340 for e in data.alerts)
    assert (tmp_path / "report.csv").exists()


def named(path: Path, names: list[str], room: str = "made") -> None:
    """Participants who stay 60 s: the first is sad 40 s, the second 20 s, the rest happy."""
    w = RecordingWriter(path, {"room": room})
    w.add(Welcome(7, 0, MODEL.id, 2, 20.0, 12.0).serialize(), T0)
    w.add(ModelMsg(MODEL.id, MODEL.data).serialize(), T0)
    joins = tuple((i + 1, n) for i, n in enumerate(names))
    w.add(Frame(0, 1, b"", joins, (), (), 1).serialize(), T0)
    sad_for = [0] * len(names)
    sad_for[-1], sad_for[-2] = 40, 20                    # the last joiners were the sad ones
    for s in range(61):
        pts = b"".join((i + 1).to_bytes(2, "big") + (SAD if s < sad_for[i] else HAPPY)
                       for i in range(len(names)))
        w.add(Frame(s + 1, 0, pts, (), (), (), 1).serialize(), T0 + s * 10**9)
    w.close()


def test_report_draws_names_as_text_in_cjk_fonts_sorted_by_the_alert_region(
        tmp_path: Path) -> None:
    import warnings

    names = ["Aiko", "$\\notacommand$ Ben", "山田 花子", "Zoë"]
    named(tmp_path / "n.mcap", names)
    tl = build_timeline(read_recording(tmp_path / "n.mcap"))
    data = report_data(tl, rules=(AlertRule("sadness", 0.2, 5.0),))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig = render(data, tmp_path / "n.png", "room $\\alpha$ 7b")   # no mathtext error
    missing = [str(w.message) for w in caught if "missing from font" in str(w.message)]
    assert missing == []                                   # CJK glyphs, not empty boxes
    texts = [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))
             if hasattr(t, "get_text")]
    assert any("room $\\alpha$ 7b" in t for t in texts)    # the title as typed
    table = fig.axes[2].tables[0]
    col = [table[r, 0].get_text().get_text() for r in range(1, len(names) + 1)]
    assert col[:2] == ["Zoë", "山田 花子"], col           # most time in sadness first
    # The legend says what the axes mean on this map: anger is at x = +1 on the paper's.
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "happy, anger (+1)" in legend[0] and "pleasure" not in " ".join(legend), legend


def test_a_short_report_counts_seconds_and_the_command_writes_a_csv(tmp_path: Path) -> None:
    named(tmp_path / "s.mcap", ["Aiko", "Ben", "Chloé"], room="secret-class")
    out = subprocess.run([sys.executable, "-m", "emolink", "report", str(tmp_path / "s.mcap"),
                          "--out", str(tmp_path / "s.html"), "--anonymise"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = (tmp_path / "s.csv").read_text(encoding="utf-8-sig").splitlines()
    assert rows[0].startswith("participant,seconds recorded,seconds happy")
    assert len(rows) == 4 and rows[1].startswith("P003,")       # 40 s in sadness: first
    page = (tmp_path / "s.html").read_text(encoding="utf-8")
    assert "secret-class" not in page and "room (anonymised)" in page
    tl = build_timeline(read_recording(tmp_path / "s.mcap"))
    fig = render(report_data(tl), tmp_path / "s.png", "short")
    top = [a for a in fig.axes[0].child_axes]
    labels = [a.get_xlabel() for a in top]
    assert labels == ["elapsed seconds"], labels           # 60 s: not 0.02-minute steps


def comings_and_goings_recording(path: Path, names: list[str]) -> None:
    """A class of 70 s: names[0] reloads at 20 s (left, then back under a new id), names[1]
    leaves at 40 s for good, the hub restarts at 50 s (everyone new ids); names[2:] and
    everyone but names[1] sad."""
    w = RecordingWriter(path, {"room": "7b"})

    def welcome(epoch: int, t_s: float) -> None:
        w.add(Welcome(epoch, 0, MODEL.id, 2, 20.0, 12.0).serialize(), T0 + int(t_s * 1e9))
        w.add(ModelMsg(MODEL.id, MODEL.data).serialize(), T0 + int(t_s * 1e9))
    welcome(7, 0)
    ids = {n: i + 1 for i, n in enumerate(names)}
    w.add(Frame(0, 1, b"", tuple((i, n) for n, i in ids.items()), (), (), 1).serialize(), T0)
    tick = 1
    for s in range(71):
        t = T0 + s * 10**9
        joins: tuple[tuple[int, str], ...] = ()
        leaves: tuple[int, ...] = ()
        flags = 0
        if s == 20:                                  # a reload: the same name, a new id
            leaves, ids[names[0]] = (ids[names[0]],), 90
            w.add(Frame(tick, 0, b"", (), leaves, (), 1).serialize(), t)
            tick += 1
            joins, leaves = ((90, names[0]),), ()
        if s == 40:
            leaves = (ids.pop(names[1]),)
        if s == 50:                                  # a restarted hub: all new ids
            welcome(8, s)
            ids = {n: i + 200 for i, n in enumerate(ids)}
            joins, flags = tuple((i, n) for n, i in ids.items()), 1
        pts = b"".join(i.to_bytes(2, "big") + (HAPPY if n == names[1] else SAD)
                       for n, i in ids.items())
        w.add(Frame(tick, flags, pts, joins, leaves, (), 1).serialize(), t)
        tick += 1
    w.close()


def test_the_report_counts_people_and_shows_joins_leaves_and_who_alerted(
        tmp_path: Path) -> None:
    names = ["Aiko", "Ben", "山田 花子", "سارا أحمد", "दीपा", "สมชาย"]
    comings_and_goings_recording(tmp_path / "7b.mcap", names)
    out = subprocess.run([sys.executable, "-m", "emolink", "report", str(tmp_path / "7b.mcap"),
                          "--out", str(tmp_path / "7b.html"), "--alert", "sadness:0.5:5"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    # People, not connections: 6 people over 6 + 1 (reload) + 5 (restart) = 12 joins.
    assert out.stdout.startswith("6 participants (12 joins: a reload or reconnect is the same "
                                 "person), 1.2 min, 1 alert; wrote "), out.stdout
    assert out.stderr == ""                   # no missing-glyph warning on the terminal
    page = (tmp_path / "7b.html").read_text(encoding="utf-8")
    assert "6 participants (12 joins" in page
    moves = page[page.index("<h2>Joins and leaves</h2>"):]
    for said in ("Aiko</span> left", "Aiko</span> joined again", "Ben</span> left",
                 "山田 花子</span> joined again"):
        assert said in moves, said
    assert moves.count("Ben</span> joined again") == 0          # Ben was gone by the restart
    alerts = page[page.index("<h2>Alerts</h2>"):page.index("<h2>Share")]
    assert alerts.count("<li>") == 1
    assert "<bdi>Aiko</bdi>, " in alerts and "<bdi>山田 花子</bdi>" in alerts \
        and "<bdi>سارا أحمد</bdi>" in alerts, alerts         # each name isolated
    assert "Ben" not in alerts                                  # Ben was happy
    raw = (tmp_path / "7b.csv").read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf")                     # the BOM a spreadsheet reads
    rows = list(csv.reader(raw.decode("utf-8-sig").splitlines()))
    assert rows[0][-3:] == ["joins", "first joined", "last left"]
    by_name = {r[0]: r for r in rows[1:]}
    assert set(by_name) == set(names)
    assert by_name["Aiko"][-3] == "3" and by_name["Aiko"][-1] == ""   # there at the end
    assert by_name["Ben"][-3] == "1" and by_name["Ben"][-1] != ""


def test_the_report_picture_is_as_tall_as_its_table_and_names_the_alerted(
        tmp_path: Path) -> None:
    import warnings

    names = ["Aiko", "Ben", "山田 花子", "سارا أحمد", "दीपा"]
    comings_and_goings_recording(tmp_path / "p.mcap", names)
    tl = build_timeline(read_recording(tmp_path / "p.mcap"))
    data = report_data(tl, rules=(AlertRule("sadness", 0.5, 5.0),))
    assert data.alert_names == [("Aiko", "سارا أحمد", "दीपा", "山田 花子")]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig = render(data, tmp_path / "p.png", "room 7b")
    # (a ResourceWarning of another test's loop, collected meanwhile, is not the picture's)
    assert [str(w.message) for w in caught if not issubclass(w.category, ResourceWarning)] == []
    img = np.asarray(Image.open(tmp_path / "p.png").convert("L"))
    inked = np.flatnonzero((img < 200).any(axis=1))
    assert img.shape[0] - inked[-1] < 30, (img.shape, inked[-1])    # ~180 px blank before
    caption = [t.get_text() for t in fig.axes[1].texts if t.get_text().startswith("alert")]
    assert caption == ["alert: sadness 80%\nAiko, سارا أحمد and 2 more"], caption
    table = fig.axes[2].tables[0]
    head = [table[0, c].get_text().get_text() for c in range(5)]
    assert head == ["participant", "minutes", "joined", "left", "joins"]
    title = fig.axes[2].get_title(loc="left")
    assert title.endswith("5 participants (10 joins: a reload or reconnect is the same person)")


def test_one_participant_is_one_participant(tmp_path: Path) -> None:
    w = RecordingWriter(tmp_path / "one.mcap", {"room": "solo"})
    w.add(Welcome(7, 0, MODEL.id, 2, 20.0, 12.0).serialize(), T0)
    w.add(ModelMsg(MODEL.id, MODEL.data).serialize(), T0)
    w.add(Frame(0, 1, b"", ((1, "Aiko"),), (), (), 1).serialize(), T0)
    for s in range(13):
        w.add(Frame(s + 1, 0, (1).to_bytes(2, "big") + HAPPY, (), (), (), 1).serialize(),
              T0 + s * 10**9)
    w.close()
    out = subprocess.run([sys.executable, "-m", "emolink", "report", str(tmp_path / "one.mcap"),
                          "--out", str(tmp_path / "one.png")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("1 participant, 0.2 min, 0 alerts; wrote "), out.stdout
    # Names the hub holds as one seat ("Aiko", later "AIKO") are one person, shown as first seen.
    named(tmp_path / "two.mcap", ["Aiko", "Ben"])
    tl = build_timeline(read_recording(tmp_path / "two.mcap"))
    data = report_data(replace(tl, names=["Aiko", "AIKO"]))
    assert data.names == ["Aiko", "Aiko"]
    assert head_count(data) == "1 participant (2 joins: a reload or reconnect is the same person)"
