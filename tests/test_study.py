"""The recognition study (issue 29, item 6) without a browser: the plan, the statistics against
hand-computed values, the researcher's server on a real socket (its bounds and refusals), and
the report command on a CSV written by hand."""

from __future__ import annotations

import asyncio
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from emolink.cli import main as cli
from emolink.model import EmotionModel
from emolink.model.teaching import load_teaching
from emolink.study.plan import (
    COLUMNS,
    NONE,
    Answer,
    Stimulus,
    StudyError,
    Trial,
    answer_from_page,
    answer_from_row,
    make_plan,
    stimuli,
)
from emolink.study.report import read_answers
from emolink.study.server import MAX_BODY, Study, StudyServer
from emolink.study.stats import size_stats, study_stats, wilson

PAPER = load_teaching("paper-v2")


def test_the_plan_is_every_face_and_midpoint_at_every_size_in_a_seeded_order() -> None:
    s = stimuli(PAPER)
    assert [x.shown for x in s[:5]] == list(PAPER.labels)
    between = {x.shown: x.point for x in s if x.kind == "between"}
    assert len(between) == 8                      # the edges of the 4 triangles, each once
    assert between["happy+surprise"] == (0.0, 1.0)
    assert between["surprise+neutral"] == (-0.5, 0.5)
    plan = make_plan(PAPER, [48, 256], seed=7)
    assert [t.index for t in plan] == list(range(26))
    assert sorted((t.stimulus.shown, t.size) for t in plan) == \
        sorted((x.shown, size) for size in (48, 256) for x in s)
    assert plan == make_plan(PAPER, [48, 256], seed=7)
    assert [t.stimulus for t in plan] != [t.stimulus for t in make_plan(PAPER, [48, 256], 8)]
    ekman = load_teaching("ekman3d")
    assert len(make_plan(ekman, [64], 1)) == 7 + len(ekman.edges())
    for bad in ([], [8], [48, 48], [1000]):
        with pytest.raises(StudyError):
            make_plan(PAPER, bad, 1)


def test_wilson_intervals_equal_the_published_values() -> None:
    # Wilson score intervals, z = 1.96 (e.g. Brown, Cai and DasGupta 2001; Newcombe 1998):
    # 0/10: 0 to 0.2775; 5/10: 0.2366 to 0.7634; 8/10: 0.4902 to 0.9433; 10/10: 0.7225 to 1.
    lo, hi = wilson(np.array([0, 5, 8, 10]), np.array([10, 10, 10, 10]))
    assert np.allclose(lo, [0.0, 0.2366, 0.4902, 0.7225], atol=5e-5)
    assert np.allclose(hi, [0.2775, 0.7634, 0.9433, 1.0], atol=5e-5)
    # 1/1 by hand: p = 1, d = 1 + z^2 = 4.8415; centre = (1 + z^2/2) / d; half = z/d * z/2.
    z = 1.959963984540054
    d = 1 + z * z
    lo1, hi1 = wilson(1, 1)
    assert math.isclose(float(lo1), (1 + z * z / 2) / d - z * z / 2 / d, rel_tol=1e-12)
    assert float(hi1) == 1.0
    lo0, hi0 = wilson(0, 0)
    assert math.isnan(float(lo0)) and math.isnan(float(hi0))


def _answer(shown: str, word: str, size: int, placed: tuple[float, float],
            point: tuple[float, float], kind: str = "face") -> Answer:
    return Answer("p1", "t", Trial(0, Stimulus(kind, shown, point), size), word, placed, 0)


def test_confusion_accuracy_and_placement_error_per_size_by_hand() -> None:
    labels, words = ("a", "b"), ("a", "b", NONE)
    A, B = (1.0, 0.0), (-1.0, 0.0)
    answers = [
        # size 48: a -> a, a -> b, b -> none, b -> b; errors 0.3, 0.4, 0.0, 0.5 (3-4-5)
        _answer("a", "a", 48, (0.7, 0.0), A), _answer("a", "b", 48, (1.0, 0.4), A),
        _answer("b", NONE, 48, B, B), _answer("b", "b", 48, (-0.7, 0.4), B),
        # size 256: a -> a twice, b -> b; the midpoint -> a, error 0.2
        _answer("a", "a", 256, A, A), _answer("a", "a", 256, A, A),
        _answer("b", "b", 256, B, B),
        _answer("a+b", "a", 256, (0.2, 0.0), (0.0, 0.0), kind="between"),
    ]
    small, big, both = study_stats(answers, labels, words)
    assert small.size == 48 and big.size == 256 and both.size is None
    assert small.confusion.tolist() == [[1, 1, 0], [0, 1, 1]]
    assert big.confusion.tolist() == [[2, 0, 0], [0, 1, 0]]
    assert both.confusion.tolist() == [[3, 1, 0], [0, 2, 1]]
    assert small.accuracy.tolist() == [0.5, 0.5] and both.overall == (5, 7)
    assert np.allclose(both.accuracy, [0.75, 2 / 3])
    lo, hi = wilson(np.array([1, 3, 2]), np.array([2, 4, 3]))
    assert np.allclose(small.lo, lo[[0, 0]]) and np.allclose(both.hi, hi[[1, 2]])
    assert math.isclose(small.error_faces, (0.3 + 0.4 + 0.0 + 0.5) / 4)
    assert math.isclose(big.error_faces, 0.0) and math.isnan(small.error_between)
    assert math.isclose(big.error_between, 0.2) and math.isclose(big.error_all, 0.2 / 4)
    assert big.between == ("a+b",) and big.between_words.tolist() == [[1, 0, 0]]
    with pytest.raises(StudyError, match="word"):
        size_stats([_answer("a", "c", 48, A, A)], labels, words)


def test_an_answer_from_the_page_is_checked_and_its_row_reads_back() -> None:
    trial = make_plan(PAPER, [48], 3)[0]
    words = (*PAPER.labels, NONE)
    a = answer_from_page({"word": NONE, "placed": [0.25, -1], "ms": 1234.4}, "p", "paper-v2",
                         trial, words)
    row = dict(zip(COLUMNS, a.row(), strict=True))
    assert row["word"] == NONE and row["placed_z"] == "" and row["ms"] == "1234"
    assert answer_from_row(row) == a
    for bad in ({"word": "joy", "placed": [0, 0], "ms": 1},
                {"word": "happy", "placed": [0, 2], "ms": 1},
                {"word": "happy", "placed": [0], "ms": 1},
                {"word": "happy", "placed": [0, True], "ms": 1},
                {"word": "happy", "placed": [0, 0], "ms": -1},
                {"word": "happy", "placed": "0,0", "ms": 1}):
        with pytest.raises(StudyError):
            answer_from_page(bad, "p", "paper-v2", trial, words)


async def _http(port: int, method: str, path: str, body: bytes = b"",
                ctype: str = "application/json", length: int | None = None,
                ) -> tuple[int, dict[str, str], bytes]:
    r, w = await asyncio.open_connection("127.0.0.1", port)
    n = len(body) if length is None else length
    w.write(f"{method} {path} HTTP/1.1\r\nHost: x\r\nContent-Type: {ctype}\r\n"
            f"Content-Length: {n}\r\n\r\n".encode() + body)
    data = await asyncio.wait_for(r.read(), 5)
    w.close()
    head, _, payload = data.partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    headers = {k.lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
    return int(lines[0].split()[1]), headers, payload


def _study(tmp_path: Path, **kw: Any) -> Study:
    return Study(PAPER, "paper-v2", EmotionModel.builtin("paper-v2").data, (48, 256),
                 tmp_path / "answers.csv", **kw)


def test_the_server_keeps_answers_in_the_file_in_order_and_refuses_the_rest(
        tmp_path: Path) -> None:
    study = _study(tmp_path, max_participants=2)

    async def main() -> None:
        async with StudyServer(study).running() as srv:
            port = srv.port
            status, headers, page = await _http(port, "GET", "/")
            assert status == 200 and b"study.js" in page
            assert "script-src 'self'" in headers["content-security-policy"]
            status, _, model = await _http(port, "GET", "/model")
            assert model == EmotionModel.builtin("paper-v2").data
            assert (await _http(port, "GET", "/app/renderer.js"))[0] == 200
            assert (await _http(port, "GET", "/app/../cli.py"))[0] == 404
            status, _, body = await _http(port, "POST", "/study/start", b"{}")
            plan = json.loads(body)
            assert status == 200 and len(plan["trials"]) == 26
            assert plan["words"] == [*PAPER.labels, NONE] and "kind" not in plan["trials"][0]
            pid = plan["participant"]

            def answer(trial: int, word: str = "happy") -> bytes:
                return json.dumps({"participant": pid, "trial": trial, "word": word,
                                   "placed": [0.5, 0.5], "ms": 900}).encode()
            assert (await _http(port, "POST", "/study/answer", answer(0)))[0] == 200
            assert (await _http(port, "POST", "/study/answer", answer(0)))[0] == 409  # once
            assert (await _http(port, "POST", "/study/answer", answer(2)))[0] == 409  # in order
            assert (await _http(port, "POST", "/study/answer", answer(1, "joy")))[0] == 400
            assert (await _http(port, "POST", "/study/answer", answer(1), ctype="text/plain")
                    )[0] == 415                           # another origin's form cannot post
            assert (await _http(port, "POST", "/study/answer", b"x" * 10,
                                length=MAX_BODY + 1))[0] == 413
            assert (await _http(port, "POST", "/study/answer", b"[1]"))[0] == 400
            other = json.dumps({"participant": "nobody", "trial": 0, "word": "happy",
                                "placed": [0, 0], "ms": 1}).encode()
            assert (await _http(port, "POST", "/study/answer", other))[0] == 404
            for i in range(1, 26):
                assert (await _http(port, "POST", "/study/answer", answer(i)))[0] == 200
            assert (await _http(port, "POST", "/study/answer", answer(26)))[0] == 409  # no more
            assert (await _http(port, "POST", "/study/start", b"{}"))[0] == 200
            assert (await _http(port, "POST", "/study/start", b"{}"))[0] == 503       # full
            assert (await _http(port, "PUT", "/study/start", b"{}"))[0] == 405
            # A head past the limit is refused, not read without end.
            r, w = await asyncio.open_connection("127.0.0.1", port)
            w.write(b"GET / HTTP/1.1\r\nX: " + b"a" * 9000 + b"\r\n\r\n")
            assert (await asyncio.wait_for(r.read(), 5)).startswith(b"HTTP/1.1 431")
            w.close()
    asyncio.run(asyncio.wait_for(main(), 30))
    rows = list(csv.DictReader((tmp_path / "answers.csv").open(newline="")))
    assert len(rows) == 26 == study.rows and {r["participant"] for r in rows} == {
        rows[0]["participant"]}
    assert [int(r["trial"]) for r in rows] == list(range(26))
    assert len(read_answers(tmp_path / "answers.csv")) == 26
    # The file is appended to by a second run; another kind of file is refused.
    _study(tmp_path)
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(StudyError, match="not a study"):
        Study(PAPER, "paper-v2", b"", (48,), tmp_path / "other.csv")


def test_study_report_writes_the_html_and_png(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    plan = make_plan(PAPER, [48, 256], 5)
    out = tmp_path / "answers.csv"
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for t in plan:
            word = t.stimulus.shown if t.stimulus.kind == "face" else NONE
            w.writerow(Answer("p", "paper-v2", t, word, t.stimulus.point, 100).row())
    assert cli(["study", "report", str(out), "--out", str(tmp_path / "study.html")]) == 0
    page = (tmp_path / "study.html").read_text()
    assert "48 px: 5 of 5 right" not in page          # the PNG's title, not the page's
    assert "teaching faces 5 of 5 right" in page and "10 of 10 right" in page
    assert (tmp_path / "study.png").read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in capsys.readouterr().out
    (tmp_path / "bad.csv").write_text(",".join(COLUMNS) + "\n" + "p,paper-v2,x" + "\n")
    assert cli(["study", "report", str(tmp_path / "bad.csv"), "--out",
                str(tmp_path / "b.html")]) == 1
