"""Make the README's picture of a recognition study's report, on purpose (tests never write into
docs/): a scripted run, not people. Scripted participants take the study over HTTP exactly as the
page does (POST /study/start, then one POST /study/answer per trial, in order) from a real study
server on loopback; ``emolink study report`` then reads the CSV it wrote.

    .venv/bin/python scripts/study_shots.py       # docs/study-report.html and .png

The script's observers are made up and say nothing about the faces: each reads a teaching face
right with a chance that grows with its size (70 % at 48 px, 90 % at 256 px), else picks another
word; a face halfway between two is called one of its two ends, or "none of these"; each places
the face near where it was sent. What the picture shows is the report's form: the confusion
matrix per size, read row by row (the face shown) against the word picked.
"""

from __future__ import annotations

import asyncio
import json
import random
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from emolink.model import EmotionModel, load_teaching  # noqa: E402
from emolink.study.server import Study, StudyServer  # noqa: E402

DOCS = ROOT / "docs"
SET = "paper-v2"
SIZES = (48, 256)
PEOPLE = 24
SEED = 20261222
RIGHT = {48: 0.70, 256: 0.90}       # the scripted observers' chance of the right word
NONE = "none of these"


async def post(port: int, path: str, data: dict[str, Any]) -> dict[str, Any]:
    body = json.dumps(data).encode()
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                 f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n".encode() + body)
    await writer.drain()
    raw = await reader.read()
    writer.close()
    head, _, payload = raw.partition(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 200"):
        raise SystemExit(f"{path}: {head.splitlines()[0].decode()} {payload.decode()}")
    out: dict[str, Any] = json.loads(payload)
    return out


def choose(rng: random.Random, point: list[float], size: int, faces: list[Any],
           words: list[str]) -> str:
    """A scripted observer's word for the face at ``point``."""
    dist = sorted((sum((a - b) ** 2 for a, b in zip(point, p, strict=True)), lb)
                  for lb, p in faces)
    if dist[0][0] < 1e-6:                           # a teaching face
        if rng.random() < RIGHT[size]:
            return str(dist[0][1])
        return rng.choice([w for w in words if w != dist[0][1]])
    return rng.choice([str(dist[0][1]), str(dist[1][1]), NONE])


async def run(out: Path) -> None:
    ts = load_teaching(SET)
    study = Study(ts, SET, EmotionModel.builtin(SET).data, SIZES, out)
    rng = random.Random(SEED)
    async with StudyServer(study).running() as server:
        for _ in range(PEOPLE):
            plan = await post(server.port, "/study/start", {})
            for i, trial in enumerate(plan["trials"]):
                word = choose(rng, trial["point"], trial["size"], plan["faces"], plan["words"])
                placed = [max(-1.0, min(1.0, v + rng.gauss(0, 0.2))) for v in trial["point"]]
                await post(server.port, "/study/answer", {
                    "participant": plan["participant"], "trial": i, "word": word,
                    "placed": placed, "ms": rng.randint(900, 4000)})


def main() -> int:
    DOCS.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        answers = Path(tmp) / "answers.csv"
        asyncio.run(run(answers))
        report = DOCS / "study-report.html"
        subprocess.run([sys.executable, "-m", "emolink", "study", "report", str(answers),
                        "--out", str(report)], check=True)
    print(f"{report.relative_to(ROOT)} and {report.with_suffix('.png').relative_to(ROOT)}: "
          f"{PEOPLE} scripted participants, sizes {SIZES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
