"""``emolink train`` and ``emolink model``."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..errors import EmolinkError
from ..model import (
    BUILTIN_SETS,
    DEFAULT_SET,
    FACES,
    EmotionModel,
    fit_report,
    load_teaching,
    save_weights,
    train,
)
from ..model.train import BLEND_MARGIN, DEFAULT_EPOCHS, DEFAULT_SEED, TEACH_TOLERANCE
from .args import SubParsers, add_command, check_writable, point_arg, positive_int


def register(sub: SubParsers) -> None:
    p = add_command(sub, "train", "train a model on a teaching set and print its fit",
                    run_train)
    p.add_argument("--teach", default=DEFAULT_SET,
                   help=f"teaching set: {', '.join(repr(n) for n in BUILTIN_SETS)} or a TOML "
                        f"file (default: {DEFAULT_SET})")
    p.add_argument("--out", default=None,
                   help="write the weights here, only if the fit meets its bounds "
                        "(default: don't write)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"default {DEFAULT_SEED}")
    p.add_argument("--epochs", type=positive_int, default=DEFAULT_EPOCHS,
                   help=f"default {DEFAULT_EPOCHS}")

    p = add_command(sub, "model", "print a model's id, topology and face at a point", run_model)
    p.add_argument("--weights", default=None,
                   help=f"weights file, or a built-in name (default: {DEFAULT_SET})")
    p.add_argument("--at", type=point_arg, default=None, metavar="X,Y[,Z]",
                   help="emotion point, e.g. -1,1 (default: the origin)")


def load_model(spec: str | None) -> EmotionModel:
    """A model from a weights path or a built-in name; ``None`` is the default model."""
    if spec is None:
        return EmotionModel.builtin()
    if spec in BUILTIN_SETS:
        return EmotionModel.builtin(spec)
    return EmotionModel.load(spec)


def run_train(args: argparse.Namespace) -> int:
    check_writable(args.out, "--out")       # before minutes of training, not after
    ts = load_teaching(args.teach)
    print(f"training {ts.dims}-7-{len(ts.table)} (face v{ts.table.face}) on '{ts.name}' "
          f"({len(ts.labels)} faces, {len(ts.blends)} blend groups), seed {args.seed}")
    tty = sys.stdout.isatty()

    def progress(epoch: int, epochs: int, loss: float) -> None:
        line = f"  epoch {epoch:5d}/{epochs}  loss {loss:.6f}"
        print(("\r" + line) if tty else line, end="" if tty and epoch < epochs else "\n",
              flush=True)

    w = train(ts, seed=args.seed, epochs=args.epochs, progress=progress)
    model = EmotionModel.from_weights(w, ts.table)
    # Report on the float32 model peers will actually run.
    report = fit_report(model.weights(), ts)
    print(f"\nfit at teaching points (|error|, normalised; tolerance {TEACH_TOLERANCE}):")
    print("  " + f"{'face':<10}" + "".join(f"{n:>13}" for n in ts.table.names))
    for label, row in zip(ts.labels, report.teach_error, strict=True):
        print("  " + f"{label:<10}" + "".join(f"{v:13.4f}" for v in row))
    a, b, param = report.worst_edge
    where = f" ({a} - {b}, {param})" if a else ""
    print(f"max teaching error: {report.max_teach_error:.4f} (<= {TEACH_TOLERANCE})")
    print(f"worst blend overshoot: {report.worst_overshoot:.4f} (<= {BLEND_MARGIN}){where}")
    print(f"model id: {model.id}")
    if not report.ok:
        # Weights that miss their bounds would draw wrong faces on every peer: never write them.
        unwritten = f"; {args.out} not written" if args.out else ""
        print(f"emolink train: the fit misses its bounds{unwritten}", file=sys.stderr)
        return 1
    if args.out:
        try:
            save_weights(model.weights(), args.out, model.table)
        except OSError as exc:
            raise EmolinkError(f"--out {args.out}: cannot write ({exc.strerror})") from None
        print(f"weights written to {args.out} ({len(model.data)} bytes)")
    return 0


def run_model(args: argparse.Namespace) -> int:
    model = load_model(args.weights)
    at = args.at if args.at is not None else (0.0,) * model.dims
    if len(at) != model.dims:
        print(f"emolink model: error: --at needs {model.dims} numbers for this model",
              file=sys.stderr)
        return 2
    values = model.physical(np.array([at]))[0]
    vocab = {p.name: p for p in FACES[model.face]}
    print(f"model id: {model.id}")
    print(f"topology: {model.dims}-7-{model.outputs} (sigmoid), face v{model.face}, "
          f"{len(model.data)} bytes of weights")
    print(f"at {', '.join(f'{v:g}' for v in at)}:")
    for name, lo, hi, v in zip(model.table.names, model.table.lo, model.table.hi, values,
                               strict=True):
        p = vocab[name]
        print(f"  {name:<13} {v:8.3f} {p.unit:<13} [{lo:g} .. {hi:g}]  {p.meaning}")
    return 0
