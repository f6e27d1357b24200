"""Train the built-in teaching sets and write what ships from them: each set's weights file
(emolink/model/data/NAME.emow, only if its fit meets the bounds) and the browser's built-in copy
of the default model (emolink/web/static/weights.js).

    .venv/bin/python scripts/ship_models.py          # write
    .venv/bin/python scripts/ship_models.py --check  # only say whether the files are current

Training is the same bits on every CPU (emolink/model/mlp.py), so this rewrites the shipped files
byte for byte unless a teaching file changed; tests/test_model.py checks that it would.
"""

from __future__ import annotations

import argparse
import base64
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from emolink.model import (  # noqa: E402
    BUILTIN_SETS,
    DEFAULT_SET,
    EmotionModel,
    fit_report,
    load_teaching,
    train,
)

DATA = ROOT / "emolink" / "model" / "data"
WEIGHTS_JS = ROOT / "emolink" / "web" / "static" / "weights.js"


def weights_js(model: EmotionModel) -> str:
    b64 = base64.b64encode(model.data).decode()
    body = " +\n".join(f'  "{b64[i:i + 94]}"' for i in range(0, len(b64), 94))
    return (f"// The built-in model (emolink/model/data/{DEFAULT_SET}.emow, id {model.id}: the\n"
            "// default, the paper's map with v2 faces) as base64, so a face can be drawn with no\n"
            "// hub at all; tests check it equals the Python package's file byte for byte. Made\n"
            "// by scripts/ship_models.py.\n"
            f'export const DEFAULT_ID = "{model.id}";\n'
            f"export const DEFAULT_WEIGHTS_B64 =\n{body};\n"
            "// The names emolink.js imports the built-in model by (from when it was the seed's,\n"
            "// paper.emow, 8a8c7e4ed973): the same default model.\n"
            "export const PAPER_ID = DEFAULT_ID;\n"
            "export const PAPER_WEIGHTS_B64 = DEFAULT_WEIGHTS_B64;\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    args = ap.parse_args()
    stale = []
    for name in BUILTIN_SETS:
        ts = load_teaching(name)
        model = EmotionModel.from_weights(train(ts), ts.table)
        report = fit_report(model.weights(), ts)
        print(f"{name}: {model.dims}-7-{model.outputs}, id {model.id}, {len(model.data)} bytes, "
              f"teaching error {report.max_teach_error:.4f}, overshoot "
              f"{report.worst_overshoot:.4f} {report.worst_edge}")
        if not report.ok:
            print(f"{name}: the fit misses its bounds; not written", file=sys.stderr)
            return 1
        files = [(DATA / f"{name}.emow", model.data)]
        if name == DEFAULT_SET:
            files.append((WEIGHTS_JS, weights_js(model).encode()))
        for path, data in files:
            if not path.exists() or path.read_bytes() != data:
                stale.append(path)
                if not args.check:
                    path.write_bytes(data)
    for path in stale:
        print(f"{'stale' if args.check else 'wrote'}: {path.relative_to(ROOT)}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
