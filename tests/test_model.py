"""The shared emotion model: backprop, reproducibility, fit bounds, files, ids."""

from __future__ import annotations

import importlib
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from emolink.errors import ModelError, TeachingSetError, WeightsError
from emolink.model import (
    EmotionModel,
    fit_report,
    load_teaching,
    parse_teaching,
    train,
    weights_from_bytes,
    weights_to_bytes,
)
from emolink.model.mlp import Weights, backward, exp, fold_sum, forward, init_weights, loss
from emolink.model.train import BLEND_MARGIN, TEACH_TOLERANCE, cos_pi, training_data


def test_backprop_matches_finite_differences() -> None:
    rng = np.random.default_rng(0)
    w = init_weights(3, rng)
    for a in w.arrays():
        a += rng.normal(0, 0.5, a.shape)
    x = rng.uniform(-1, 1, (9, 3))
    t = rng.uniform(0, 1, (9, 6))
    s = rng.uniform(0.5, 2.0, 9)
    h, y = forward(w, x)
    grad = backward(w, x, h, y, t, s)
    eps = 1e-6
    for arr, g in zip(w.arrays(), grad.arrays(), strict=True):
        for idx in np.ndindex(arr.shape):
            old = arr[idx]
            arr[idx] = old + eps
            up = loss(forward(w, x)[1], t, s)
            arr[idx] = old - eps
            down = loss(forward(w, x)[1], t, s)
            arr[idx] = old
            assert g[idx] == pytest.approx((up - down) / (2 * eps), rel=1e-4, abs=1e-9)


def test_training_is_deterministic_by_seed() -> None:
    ts = load_teaching("paper")
    a = train(ts, seed=3, epochs=300)
    b = train(ts, seed=3, epochs=300)
    c = train(ts, seed=4, epochs=300)
    assert weights_to_bytes(a) == weights_to_bytes(b)
    assert weights_to_bytes(a) != weights_to_bytes(c)


@pytest.mark.parametrize("name", ["paper-v2", "paper", "ekman3d"])
def test_retraining_reproduces_shipped_weights(name: str) -> None:
    # Byte for byte on every CPU: training uses only correctly rounded operations in a fixed
    # order (mlp.py). scripts/test runs this under each OpenBLAS kernel the CPU can execute and
    # at numpy's baseline SIMD level.
    ts = load_teaching(name)
    assert weights_to_bytes(train(ts), ts.table) == EmotionModel.builtin(name).data


def numpy_dispatched_features() -> list[str]:
    """The SIMD features numpy dispatches to on this CPU: the names NPY_DISABLE_CPU_FEATURES
    takes (numpy 2.4 groups them, e.g. X86_V3 for AVX2 and FMA3; scripts/test reads the same)."""
    try:
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:                                 # numpy 1.x
        umath = importlib.import_module("numpy.core._multiarray_umath")
    found = getattr(umath, "__cpu_features__", {})
    return [f for f in getattr(umath, "__cpu_dispatch__", []) if found.get(f)]


TRAIN_BOTH = """
import hashlib
from emolink.model import EmotionModel, load_teaching, train
for name in ("paper-v2", "paper", "ekman3d"):
    ts = load_teaching(name)
    w = train(ts)
    print(name, hashlib.sha256(w.flat().tobytes()).hexdigest(),
          EmotionModel.from_weights(w, ts.table).id)
"""


def test_training_is_bit_identical_under_another_blas_kernel_and_simd_level() -> None:
    # The oldest OpenBLAS kernel and numpy's baseline loops stand in for another CPU, against
    # what this one picks by itself; the float64 weights must agree to the last bit.
    oldest = "Prescott" if platform.machine().lower() in ("x86_64", "amd64") else "ARMV8"
    plain = {k: v for k, v in os.environ.items()
             if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    other = plain | {"OPENBLAS_CORETYPE": oldest,
                     "NPY_DISABLE_CPU_FEATURES": " ".join(numpy_dispatched_features())}
    runs = [subprocess.Popen([sys.executable, "-c", TRAIN_BOTH], env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for env in (plain, other)]
    outs = [r.communicate(timeout=120) for r in runs]
    for r, (_, err) in zip(runs, outs, strict=True):
        assert r.returncode == 0, err
    assert outs[0][0] == outs[1][0]
    ids = {line.split()[0]: line.split()[2] for line in outs[0][0].splitlines()}
    assert ids == {n: EmotionModel.builtin(n).id for n in ("paper-v2", "paper", "ekman3d")}


def test_exp_and_cos_pi_are_accurate() -> None:
    z = np.linspace(-60.0, 60.0, 200001)
    np.testing.assert_allclose(exp(z), np.exp(z), rtol=4.5e-16, atol=0)      # within 2 ulp
    assert exp(np.array([0.0]))[0] == 1.0
    f = np.linspace(0.0, 1.0, 2001)
    np.testing.assert_allclose([cos_pi(float(v)) for v in f], np.cos(np.pi * f), rtol=0,
                               atol=1e-15)


def test_fold_sum_adds_in_a_fixed_pairwise_order() -> None:
    a = np.arange(1.0, 174.0)
    assert fold_sum(a) == 173 * 174 / 2
    np.testing.assert_array_equal(fold_sum(np.ones((3, 5))), [5.0, 5.0, 5.0])
    assert fold_sum(np.array([2.5])) == 2.5
    assert fold_sum(np.zeros(0)) == 0.0
    # ((1 + 1e16) + (-1e16 + 1)) pairwise, not ((1 + 1e16) - 1e16) + 1 left to right.
    assert fold_sum(np.array([1.0, 1e16, -1e16, 1.0])) == 0.0


@pytest.mark.parametrize("name", ["paper-v2", "paper", "ekman3d"])
def test_shipped_model_meets_fit_bounds(name: str) -> None:
    ts = load_teaching(name)
    model = EmotionModel.builtin(name)
    report = fit_report(model.weights(), ts)
    assert report.max_teach_error <= TEACH_TOLERANCE
    assert report.worst_overshoot <= BLEND_MARGIN
    # Cross-check the report independently along each edge with the float32 inference path.
    u = np.linspace(0, 1, 41)[:, None]
    drawn, faces = ts.table.as_drawn, ts.table.as_drawn(ts.faces)   # what renderers draw
    for a, b in ts.edges():
        got = drawn(model.normalised((1 - u) * ts.points[a] + u * ts.points[b]))
        lo = np.minimum(faces[a], faces[b]) - BLEND_MARGIN
        hi = np.maximum(faces[a], faces[b]) + BLEND_MARGIN
        assert (got >= lo).all() and (got <= hi).all()
    assert np.abs(drawn(model.normalised(ts.points)) - faces).max() <= TEACH_TOLERANCE


def test_blend_samples_are_linear_blends_inside_each_group() -> None:
    ts = load_teaching("paper")
    x, t, s = training_data(ts)
    assert len(x) > 10 * len(ts.labels)
    # Every sample is a convex blend of one group's faces at the same blend of their points.
    for xi, ti in zip(x[len(ts.labels):], t[len(ts.labels):], strict=True):
        ok = False
        for group in ts.blends:
            pts, faces = ts.points[list(group)], ts.faces[list(group)]
            bary, *_ = np.linalg.lstsq(np.vstack([pts.T, np.ones(len(group))]),
                                       np.append(xi, 1.0), rcond=None)
            if bary.min() >= -1e-9 and np.allclose(bary @ pts, xi):
                ok = ok or bool(np.allclose(bary @ faces, ti))
        assert ok
    assert (s[:len(ts.labels)] > s[len(ts.labels):].max()).all()


@pytest.mark.parametrize("name", ["paper-v2", "paper", "ekman3d"])
def test_batch_equals_single_calls_and_is_float32(name: str) -> None:
    # Exactly: a point's result is made by the same float32 operations whatever the batch, and
    # numpy's float32 tanh gives the same bits for a value alone as inside a long array.
    model = EmotionModel.builtin(name)
    pts = np.random.default_rng(1).uniform(-1, 1, (257, model.dims))
    batch = model(pts)
    assert batch.shape == (257, 6 if model.face == 1 else 12) and batch.dtype == np.float32
    singles = np.concatenate([model(p[None, :]) for p in pts])
    np.testing.assert_array_equal(batch, singles)
    for n in (2, 3, 7, 8, 9, 16, 17, 31, 64, 100):
        np.testing.assert_array_equal(model(pts[:n]), batch[:n])


def test_inputs_are_clamped_and_non_finite_rejected() -> None:
    model = EmotionModel.builtin()
    np.testing.assert_array_equal(model([[5.0, -9.0]]), model([[1.0, -1.0]]))
    for bad in ([[np.nan, 0.0]], [[0.0, np.inf]]):
        with pytest.raises(ModelError, match="finite"):
            model(bad)
    with pytest.raises(ModelError, match="shape"):
        model([[0.0, 0.0, 0.0]])


def test_three_axis_set_runs_on_three_inputs() -> None:
    model = EmotionModel.builtin("ekman3d")
    assert model.dims == 3
    ts = load_teaching("ekman3d")
    assert len(ts.labels) == 7 and "fear" in ts.labels and "disgust" in ts.labels
    assert model(ts.points).shape == (7, 12) and model.face == 2


def test_weights_round_trip_and_model_id() -> None:
    model = EmotionModel.builtin("paper")
    data = model.data
    assert len(data) == 284 < 1024
    again = EmotionModel(weights_to_bytes(weights_from_bytes(data)))
    assert again.id == model.id and again.data == data
    assert len(model.id) == 12 and int(model.id, 16) >= 0
    w = model.weights()
    w.b2[0] += 1e-3
    assert EmotionModel.from_weights(w).id != model.id
    assert EmotionModel.builtin("ekman3d").id != model.id


@pytest.mark.parametrize("data, match", [
    (b"XXXX" + bytes(280), "magic"),
    (b"EMOW\x03\x02\x07\x06" + bytes(276), "version"),
    (b"EMOW\x01\x04\x07\x06" + bytes(276), "topology"),
    (b"EMOW\x01\x02\x07\x06" + bytes(100), "284 bytes"),
    (b"EM", "bytes"),
])
def test_bad_weights_files(data: bytes, match: str) -> None:
    with pytest.raises(WeightsError, match=match):
        weights_from_bytes(data)


def test_nan_weights_rejected() -> None:
    w = EmotionModel.builtin("paper").weights()
    w.w1[0, 0] = np.nan
    with pytest.raises(WeightsError, match="NaN"):
        weights_from_bytes(weights_to_bytes(Weights(*w.arrays())))


GOOD_FACE = {"label": "a", "at": [0.0, 0.0], "eye_width": 0.1, "eye_height": 0.1,
             "brow_offset": 0.0, "brow_angle": 0.0, "mouth_offset": 0.0, "mouth_angle": 0.0}


@pytest.mark.parametrize("change, match", [
    ({"dims": 4}, "'dims'"),
    ({"name": ""}, "'name'"),
    ({"face": [GOOD_FACE]}, "'face'"),
    ({"face": [GOOD_FACE, {**GOOD_FACE, "label": "b", "at": [0.0]}]}, r"face\[1\].*'at'"),
    ({"face": [GOOD_FACE, {**GOOD_FACE, "label": "b", "eye_width": "wide"}]}, "'eye_width'"),
    ({"face": [GOOD_FACE, {**GOOD_FACE, "label": "b", "mouth_angle": 90.0}]}, "'mouth_angle'"),
    ({"face": [GOOD_FACE, {**GOOD_FACE, "label": "b", "at": [2.0, 0.0]}]}, r"\[-1, 1\]"),
    ({"face": [GOOD_FACE, GOOD_FACE]}, "duplicate label"),
    ({"face": [GOOD_FACE, {**GOOD_FACE, "label": "b", "nose": 1.0}]}, "'nose'"),
    ({"blends": [["a", "zz"]]}, "unknown face label"),
])
def test_teaching_errors_name_the_field(change: dict[str, object], match: str) -> None:
    table = {"name": "t", "dims": 2, "face": [GOOD_FACE, {**GOOD_FACE, "label": "b",
                                                           "at": [1.0, 1.0]}], **change}
    with pytest.raises(TeachingSetError, match=match):
        parse_teaching(table)


def test_user_teaching_file_loads_and_bad_toml_is_clear(tmp_path) -> None:  # type: ignore
    good = tmp_path / "mine.toml"
    good.write_text('name = "mine"\ndims = 2\n' + "".join(
        f'[[face]]\nlabel = "{lab}"\nat = [{x}, {y}]\neye_width = 0.1\neye_height = {eh}\n'
        'brow_offset = 0.0\nbrow_angle = 0.0\nmouth_offset = 0.0\nmouth_angle = 0.0\n'
        for lab, x, y, eh in [("calm", 0, 0, 0.1), ("alert", 1, 1, 0.2)]))
    ts = load_teaching(good)
    assert ts.labels == ("calm", "alert") and ts.dims == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(TeachingSetError, match="not valid TOML"):
        load_teaching(bad)
    with pytest.raises(TeachingSetError, match="cannot read"):
        load_teaching(tmp_path / "missing.toml")


@pytest.mark.parametrize("name", ["paper-v2", "paper", "ekman3d"])
def test_fast_inference_equals_the_reference_forward(name: str) -> None:
    model = EmotionModel.builtin(name)
    pts = np.random.default_rng(2).uniform(-1, 1, (500, model.dims))
    _, ref = forward(model.weights(), pts)
    np.testing.assert_allclose(model.normalised(pts), ref, rtol=0, atol=2e-6)
    # Results are fresh arrays: a later call does not change an earlier result.
    first = model.normalised(pts)
    keep = first.copy()
    model.normalised(-pts)
    np.testing.assert_array_equal(first, keep)
