"""``emolink train`` / ``emolink model`` through the real console entry point."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from emolink.model import EmotionModel


def emolink(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "emolink", *args], capture_output=True,
                          text=True, timeout=120)


def test_help_lists_subcommands() -> None:
    out = emolink("--help")
    assert out.returncode == 0
    assert "train" in out.stdout and "model" in out.stdout


def test_wrong_arguments_print_one_line_and_exit_2() -> None:
    for args in (["bogus"], ["model", "--at", "3"], ["train", "--epochs", "-1"], []):
        out = emolink(*args)
        assert out.returncode == 2, args
        assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_train_writes_weights_that_model_reads(tmp_path: Path) -> None:
    out_file = tmp_path / "w.emow"
    out = emolink("train", "--out", str(out_file))
    assert out.returncode == 0, out.stderr
    assert "max teaching error" in out.stdout and "worst blend overshoot" in out.stdout
    model_id = EmotionModel.load(out_file).id
    assert f"model id: {model_id}" in out.stdout
    assert model_id == EmotionModel.builtin().id
    shown = emolink("model", "--weights", str(out_file), "--at", "1,1")
    assert shown.returncode == 0 and model_id in shown.stdout and "mouth_curve" in shown.stdout
    assert "2-7-12 (sigmoid), face v2" in shown.stdout
    paper = emolink("model", "--weights", "paper")      # the seed's, as it always was
    assert "8a8c7e4ed973" in paper.stdout and "2-7-6 (sigmoid), face v1" in paper.stdout
    assert "mouth_angle" in paper.stdout


def test_model_errors_exit_non_zero(tmp_path: Path) -> None:
    bad = tmp_path / "bad.emow"
    bad.write_bytes(b"nope")
    out = emolink("model", "--weights", str(bad))
    assert out.returncode == 1 and len(out.stderr.strip().splitlines()) == 1
    out = emolink("model", "--weights", "ekman3d", "--at", "0,0")
    assert out.returncode == 2
    out = emolink("train", "--teach", str(tmp_path / "none.toml"))
    assert out.returncode == 1 and "cannot read" in out.stderr
