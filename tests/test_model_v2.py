"""The v2 face's parameter table and the version-2 weights file that carries it."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest

from emolink.errors import TeachingSetError, WeightsError
from emolink.model import (
    V1_TABLE,
    V2_PARAMS,
    V2_TABLE,
    EmotionModel,
    ParamTable,
    load_teaching,
    parse_teaching,
    parse_weights,
    train,
    weights_to_bytes,
)
from emolink.model.mlp import init_weights
from emolink.model.params import f32
from emolink.model.weights import table_to_bytes


def tiny(table: ParamTable, dims: int = 2, seed: int = 0) -> bytes:
    w = init_weights(dims, np.random.default_rng(seed), len(table))
    return weights_to_bytes(w, table)


def test_v2_file_layout_round_trips_and_carries_its_table() -> None:
    data = tiny(V2_TABLE)
    assert data[:8] == b"EMOW\x02\x02\x07\x0c"
    # The table follows the header: a length byte, the name, lo and hi as float32.
    assert data[8] == len("eye_width") and data[9:18] == b"eye_width"
    assert struct.unpack_from("<ff", data, 18) == (f32(0.06), f32(0.20))
    table_len = sum(1 + len(p.name) + 8 for p in V2_PARAMS)
    assert len(data) == 8 + table_len + 4 * (2 * 7 + 7 + 7 * 12 + 12) == 703
    w, table = parse_weights(data)
    assert table == V2_TABLE and table.face == 2 and w.outputs == 12
    assert weights_to_bytes(w, table) == data


def test_the_model_id_covers_names_ranges_and_order() -> None:
    base = tiny(V2_TABLE)
    ids = {EmotionModel(base).id}
    names = list(V2_TABLE.names)
    lo, hi = list(V2_TABLE.lo), list(V2_TABLE.hi)
    narrower = ParamTable(tuple(names), tuple(lo), tuple([*hi[:-1], 0.5]))
    swapped = ParamTable(tuple([names[1], names[0], *names[2:]]),
                         tuple([lo[1], lo[0], *lo[2:]]), tuple([hi[1], hi[0], *hi[2:]]))
    for t in (narrower, swapped):
        ids.add(EmotionModel(tiny(t)).id)
    assert len(ids) == 3          # same network weights, another table: another model


def test_version_1_files_are_unchanged_and_the_v1_table_is_never_version_2() -> None:
    paper = EmotionModel.builtin("paper")
    assert paper.data[:8] == b"EMOW\x01\x02\x07\x06" and len(paper.data) == 284
    assert paper.id == "8a8c7e4ed973" and paper.table == V1_TABLE and paper.face == 1
    assert weights_to_bytes(paper.weights()) == paper.data
    w = paper.weights()
    forged = b"EMOW\x02\x02\x07\x06" + table_to_bytes(V1_TABLE) + paper.data[8:]
    with pytest.raises(WeightsError, match="written as version 1"):
        parse_weights(forged)
    with pytest.raises(WeightsError, match="outputs"):
        weights_to_bytes(w, V2_TABLE)


def entry(name: bytes, lo: float, hi: float) -> bytes:
    return bytes([len(name)]) + name + struct.pack("<ff", lo, hi)


def one_output(table: bytes, outputs: int = 1) -> bytes:
    return b"EMOW\x02\x02\x07" + bytes([outputs]) + table + bytes(4 * (21 + 8 * outputs))


def test_one_parameter_table_is_a_model() -> None:
    data = one_output(entry(b"mouth_curve", -0.2, 0.2))
    m = EmotionModel(data)
    assert m.table.names == ("mouth_curve",) and m.outputs == 1
    rows = m(np.zeros((3, 2)))
    assert rows.shape == (3, 12)
    # Zero weights: every output is sigmoid(0) = 0.5, the middle of the range; the rest of the
    # face is at rest.
    j = V2_TABLE.names.index("mouth_curve")
    np.testing.assert_allclose(rows[:, j], 0.0, atol=1e-7)
    rest = [p.rest for p in V2_PARAMS]
    np.testing.assert_allclose(np.delete(rows, j, axis=1), np.delete([rest] * 3, j, axis=1),
                               atol=1e-7)


@pytest.mark.parametrize("table, outputs, match", [
    (entry(b"tail_wag", 0, 1), 1, "not one this client draws"),
    (entry(b"brow_angle", -35, 35) + entry(b"mouth_curve", -0.2, 0.2), 2, "mixes"),
    (entry(b"mouth_curve", -0.2, 0.2) * 2, 2, "twice"),
    (entry(b"mouth_curve", -0.5, 0.2), 1, "outside the drawable"),
    (entry(b"mouth_curve", 0.2, -0.2), 1, "lo < hi"),
    (entry(b"mouth_curve", float("nan"), 0.2), 1, "finite"),
    (entry(b"Mouth", 0, 1), 1, "is not"),
    (entry(b"", 0, 1), 1, "a name of 1 to 32 bytes"),
    (entry(b"mouth_curve", -0.2, 0.2)[:-3], 1, "bytes"),
    (entry(b"mouth\xffcurve", -0.2, 0.2), 1, "not ASCII"),
    (b"", 1, "ends in entry 0"),
])
def test_bad_tables_are_refused(table: bytes, outputs: int, match: str) -> None:
    data = one_output(table, outputs) if table else b"EMOW\x02\x02\x07\x01"
    with pytest.raises(WeightsError, match=match):
        parse_weights(data)


def test_bad_v2_topology_and_size() -> None:
    good = one_output(entry(b"mouth_curve", -0.2, 0.2))
    with pytest.raises(WeightsError, match="topology"):
        parse_weights(good[:7] + b"\x00" + good[8:])
    with pytest.raises(WeightsError, match="bytes"):
        parse_weights(good + b"\x00\x00\x00\x00")


V2_FACE = {p.name: p.rest for p in V2_PARAMS}


def test_a_v2_teaching_set_trains_a_d_7_12_network() -> None:
    ts = parse_teaching({"name": "t", "dims": 2, "params": "v2", "blends": [["a", "b"]],
                         "face": [{"label": "a", "at": [0.0, 0.0], **V2_FACE},
                                  {"label": "b", "at": [1.0, 1.0], **V2_FACE,
                                   "mouth_open": 0.2, "mouth_curve": 0.15}]})
    assert ts.table == V2_TABLE and ts.faces.shape == (2, 12)
    w = train(ts, epochs=400)
    m = EmotionModel.from_weights(w, ts.table)
    assert m.outputs == 12 and m.face == 2 and m.data[4] == 2
    rows = m([[1.0, 1.0], [0.0, 0.0]])
    j = V2_TABLE.names.index("mouth_open")
    assert rows[0, j] > 0.12 and rows[1, j] < 0.08


@pytest.mark.parametrize("change, match", [
    ({"params": "v3"}, "'params'"),
    ({"face": [{"label": "a", "at": [0, 0], **V2_FACE}, {"label": "b", "at": [1, 1]}]},
     "missing field 'eye_width'"),
    ({"face": [{"label": "a", "at": [0, 0], **V2_FACE},
               {"label": "b", "at": [1, 1], **V2_FACE, "brow_angle": 3.0}]}, "'brow_angle'"),
    ({"face": [{"label": "a", "at": [0, 0], **V2_FACE},
               {"label": "b", "at": [1, 1], **V2_FACE, "mouth_open": 0.5}]}, "'mouth_open'"),
])
def test_v2_teaching_errors_name_the_field(change: dict[str, object], match: str) -> None:
    table = {"name": "t", "dims": 2, "params": "v2",
             "face": [{"label": "a", "at": [0, 0], **V2_FACE},
                      {"label": "b", "at": [1, 1], **V2_FACE}], **change}
    with pytest.raises(TeachingSetError, match=match):
        parse_teaching(table)


def test_paper_set_is_still_the_seed() -> None:
    ts = load_teaching("paper")
    assert ts.table == V1_TABLE and ts.faces.shape == (5, 6)


SPEC = Path(__file__).resolve().parent.parent / "protocol.md"


def spec_models() -> str:
    text = SPEC.read_text(encoding="utf-8")
    return text.split("\n## Models\n", 1)[1].split("\n## ", 1)[0]


def test_protocol_md_weights_example_is_what_the_code_writes_and_reads() -> None:
    models = spec_models()
    m = re.search(r"Weights file example `tiny_v2`(?:[^\n]|\n(?!\n))*\n\n((?:    [0-9a-f ]+\n)+)",
                  models)
    assert m, "no tiny_v2 example in protocol.md's Models"
    data = bytes.fromhex(m.group(1).replace("\n", " "))
    w1 = np.zeros((2, 7))
    w1[0, 0] = 2.0
    w2 = np.zeros((7, 1))
    w2[0, 0] = 4.0
    from emolink.model import Weights
    table = ParamTable(("mouth_curve",), (f32(-0.2),), (f32(0.2),))
    assert data == weights_to_bytes(Weights(w1, np.zeros(7), w2, np.array([-2.0])), table)
    model = EmotionModel(data)
    assert len(data) == 144 and f"model id `{model.id}`" in models
    pts = [[1.0, 0.0], [0.0, 0.0], [-1.0, 0.3]]
    out = model.normalised(pts)[:, 0]
    curve = model.physical(pts)[:, 0]
    assert f"= {out[0]:.5f}`" in models and f"curve of {curve[0]:.5f}" in models
    assert abs(curve[1]) < 1e-6 and f"(-1, y) {curve[2]:.5f}" in models
    rows = model(pts)                          # the face: the rest, and the curve from the file
    assert rows.shape == (3, 12) and (rows[:, 8] == curve).all()
    for model_name, size in (("paper", 284), ("paper-v2", 703), ("ekman3d", 731)):
        assert len(EmotionModel.builtin(model_name).data) == size
        assert re.search(rf"{size}( bytes)? \(`{model_name}`", models), model_name


def test_protocol_md_v2_table_is_the_code_s() -> None:
    rows = re.findall(r"^\| (\d+) \| (\w+) \| [^|]+ \| (-?[\d.]+) \.\. (-?[\d.]+) \| ([^|]+) \| "
                      r"(-?[\d.]+) \|", spec_models(), re.M)
    assert [r[1] for r in rows] == [p.name for p in V2_PARAMS]
    for (_, _, lo, hi, shown, rest), p in zip(rows, V2_PARAMS, strict=True):
        assert (float(lo), float(hi), float(rest)) == (p.lo, p.hi, p.rest), p.name
        want = "all" if p.shown is None else " .. ".join(f"{v:g}" for v in p.shown)
        assert shown.strip() == want, p.name


def test_the_map_picks_the_model_its_teaching_set_names_and_the_other_way() -> None:
    from emolink.commands.demo_cmds import map_model

    ts, m = map_model(None, None)
    assert ts.name == "paper-v2" and m.id == EmotionModel.builtin().id and m.face == 2
    ts, m = map_model("paper", None)                  # --teach paper: the seed's faces
    assert ts.name == "paper" and m.id == "8a8c7e4ed973" and m.face == 1
    ts, m = map_model(None, "ekman3d")
    assert ts.name == "ekman3d" and m.dims == 3
    with pytest.raises(Exception, match="axes"):
        map_model("ekman3d", "paper")
