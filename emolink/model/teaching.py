"""Teaching sets: the hand-made faces a model is trained on, loaded from TOML files.

A teaching file holds::

    name = "paper"
    dims = 2                              # 2 or 3 emotion axes
    params = "v1"                         # optional: the face, "v1" (the seed's six) or "v2"
    axes = ["x", "y"]                     # optional axis labels
    blends = [["neutral", "happy", "surprise"], ...]   # optional simplices to blend across

    [labels.ja]                           # optional: the faces' words in a language, every
    happy = "幸福"                        # face of the set (emolink/i18n: shown in that
    ...                                   # language, else the labels themselves)

    [[face]]
    label = "happy"
    at = [1.0, 1.0]                       # emotion coordinates, each in [-1, 1]
    eye_width = 0.13                      # every parameter of the face, in physical units
    ...                                   # (params.py: V1_PARAMS or V2_PARAMS)

``blends`` lists groups of 2 or more face labels whose faces should blend linearly: training adds
samples inside each group's simplex, and the fit report checks every edge of it.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import TeachingSetError
from .params import FACES, V1_TABLE, V2_TABLE, ParamTable

BUILTIN_SETS = ("paper-v2", "paper", "ekman3d")
DEFAULT_SET = "paper-v2"
TOP_LEVEL_KEYS = ("name", "dims", "params", "axes", "blends", "face", "labels")
TABLES = {"v1": V1_TABLE, "v2": V2_TABLE}
MAX_FACES = 64


@dataclass(frozen=True)
class TeachingSet:
    """Faces at points: ``points`` ``(F, dims)`` in [-1, 1]; ``faces`` ``(F, len(table))``
    normalised over ``table``, the model's outputs."""

    name: str
    dims: int
    labels: tuple[str, ...]
    points: NDArray[np.float64]
    faces: NDArray[np.float64]
    blends: tuple[tuple[int, ...], ...]
    axes: tuple[str, ...]
    table: ParamTable = V1_TABLE
    # The faces' words per language (the [labels] tables): language -> label -> word.
    words: Mapping[str, Mapping[str, str]] = field(default_factory=dict, compare=False)

    def edges(self) -> list[tuple[int, int]]:
        """Every pair of faces that share a blend group, each once, as index pairs."""
        seen: set[tuple[int, int]] = set()
        for group in self.blends:
            for i, a in enumerate(group):
                for b in group[i + 1:]:
                    seen.add((min(a, b), max(a, b)))
        return sorted(seen)


def _field(where: str, table: dict[str, Any], key: str) -> Any:
    if key not in table:
        raise TeachingSetError(f"{where}: missing field '{key}'")
    return table[key]


def _number(where: str, value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TeachingSetError(f"{where}: field '{key}' must be a finite number, got {value!r}")
    return float(value)


def _words(source: str, raw: Any, labels: list[str]) -> dict[str, dict[str, str]]:
    """The [labels] tables: each a language's word for every face (a missing one would show a
    page half in one language)."""
    if not isinstance(raw, dict):
        raise TeachingSetError(f"{source}: field 'labels' must be tables of words by language")
    out = {}
    for lang, words in raw.items():
        where = f"{source}: labels.{lang}"
        if not isinstance(words, dict):
            raise TeachingSetError(f"{where}: must be a table of words by face label")
        unknown = sorted(set(words) - set(labels))
        missing = [lb for lb in labels if lb not in words]
        if unknown or missing:
            raise TeachingSetError(f"{where}: " + (f"unknown face label {unknown[0]!r}" if unknown
                                                   else f"no word for {missing[0]!r}"))
        for label, word in words.items():
            if not isinstance(word, str) or not word.strip():
                raise TeachingSetError(f"{where}: {label} must be a non-empty string")
        out[str(lang)] = dict(words)
    return out


def parse_teaching(data: dict[str, Any], source: str = "<teaching set>") -> TeachingSet:
    """Validate a decoded teaching table; raise TeachingSetError naming the bad field."""
    unknown_top = set(data) - set(TOP_LEVEL_KEYS)
    if unknown_top:
        # A misspelt key ("blend", "axis") would otherwise be dropped without a word.
        raise TeachingSetError(f"{source}: unknown field '{sorted(unknown_top)[0]}' "
                               f"(known: {', '.join(TOP_LEVEL_KEYS)})")
    name = _field(source, data, "name")
    if not isinstance(name, str) or not name:
        raise TeachingSetError(f"{source}: field 'name' must be a non-empty string")
    dims = _field(source, data, "dims")
    if dims not in (2, 3) or isinstance(dims, bool):
        raise TeachingSetError(f"{source}: field 'dims' must be 2 or 3, got {dims!r}")
    kind = data.get("params", "v1")
    if kind not in TABLES:
        raise TeachingSetError(f"{source}: field 'params' must be \"v1\" or \"v2\", got {kind!r}")
    table = TABLES[kind]
    face_params = FACES[table.face]
    param_names = [p.name for p in face_params]
    faces_raw = _field(source, data, "face")
    if not isinstance(faces_raw, list) or not 2 <= len(faces_raw) <= MAX_FACES:
        raise TeachingSetError(f"{source}: field 'face' must list 2 to {MAX_FACES} faces")
    labels: list[str] = []
    points: list[list[float]] = []
    faces: list[list[float]] = []
    for i, face in enumerate(faces_raw):
        where = f"{source}: face[{i}]"
        if not isinstance(face, dict):
            raise TeachingSetError(f"{where}: must be a table")
        # Before "missing": a misspelt field is both, and its spelling is the useful news.
        unknown = set(face) - {"label", "at", *param_names}
        if unknown:
            raise TeachingSetError(f"{where}: unknown field '{sorted(unknown)[0]}' "
                                   f"(known: label, at, {', '.join(param_names)})")
        label = _field(where, face, "label")
        if not isinstance(label, str) or not label:
            raise TeachingSetError(f"{where}: field 'label' must be a non-empty string")
        if label in labels:
            raise TeachingSetError(f"{where}: duplicate label '{label}'")
        at = _field(where, face, "at")
        if not isinstance(at, list) or len(at) != dims:
            raise TeachingSetError(f"{where}: field 'at' must list {dims} numbers")
        point = [_number(where, v, "at") for v in at]
        if any(abs(v) > 1.0 for v in point):
            raise TeachingSetError(f"{where}: field 'at' must lie in [-1, 1], got {point}")
        row = []
        for p in face_params:
            v = _number(where, _field(where, face, p.name), p.name)
            if not p.lo <= v <= p.hi:
                raise TeachingSetError(
                    f"{where}: field '{p.name}' = {v} is outside [{p.lo}, {p.hi}] {p.unit}")
            row.append(v)
        labels.append(label)
        points.append(point)
        faces.append(row)
    blends: list[tuple[int, ...]] = []
    blends_raw = data.get("blends", [])
    if not isinstance(blends_raw, list):
        raise TeachingSetError(f"{source}: field 'blends' must list groups of face labels")
    for j, group in enumerate(blends_raw):
        where = f"{source}: blends[{j}]"
        if not isinstance(group, list) or len(group) < 2:
            raise TeachingSetError(f"{where}: must list at least 2 face labels")
        for label in group:
            if label not in labels:
                raise TeachingSetError(f"{where}: unknown face label {label!r}")
        blends.append(tuple(labels.index(label) for label in group))
    axes = data.get("axes", ["x", "y", "z"][:dims])
    if not isinstance(axes, list) or len(axes) != dims or not all(isinstance(a, str) for a in axes):
        raise TeachingSetError(f"{source}: field 'axes' must list {dims} strings")
    return TeachingSet(
        name=name, dims=dims, labels=tuple(labels),
        points=np.array(points, dtype=np.float64),
        faces=table.normalise(np.array(faces, dtype=np.float64)),
        blends=tuple(blends), axes=tuple(axes), table=table,
        words=_words(source, data.get("labels", {}), labels))


def load_teaching(source: str | Path) -> TeachingSet:
    """Load a built-in set by name (``"paper-v2"``, the default: the paper's map with v2
    faces; ``"paper"``, the seed's; ``"ekman3d"``) or a TOML file by path."""
    if isinstance(source, str) and source in BUILTIN_SETS:
        text = resources.files("emolink.model").joinpath(f"data/{source}.toml").read_text()
        where = f"{source}.toml"
    else:
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise TeachingSetError(f"{path}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise TeachingSetError(f"{path}: not UTF-8 text (byte {exc.start}); "
                                   "save the teaching file as UTF-8") from None
        where = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TeachingSetError(f"{where}: not valid TOML ({exc})") from None
    return parse_teaching(data, where)
