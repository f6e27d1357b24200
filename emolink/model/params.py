"""The face parameters: their meaning, physical unit, range and action unit, in two faces.

**Face v1** is the seed paper's: six parameters (eyes, brows and a mouth of two straight halves),
and every version-1 weights file carries exactly these six, in this order (``V1_PARAMS``).

**Face v2** (``V2_PARAMS``) stands each parameter for a FACS action unit people look for: the
lids (AU 5, 6, 7, 43), the inner and outer brow apart (AU 1, 2, 4), a curved mouth whose corners
rise or fall (AU 12, 15), a mouth that opens round or wide (AU 25, 26, 27, 20) and an upper lip
that rises (AU 10), and a wrinkled nose (AU 9). A version-2 weights file carries its own
``ParamTable``: which of these names its outputs are, in which order, over which ranges; a name
the table leaves out is drawn at its ``rest`` value.

Lengths are in head radii (the head sphere has radius 1); angles are in degrees; lids in eye
semi-axes. The network works on values normalised to [0, 1] over each parameter's range:
``n = (v - lo) / (hi - lo)``. Some v2 ranges reach past the values that change the face
(``FaceParam.shown``: a mouth opening of 0 or less is a closed mouth): a sigmoid never reaches 0
or 1, and with room past "closed" a teaching face can be closed at a value that keeps every
parameter close to a plane over the map, which 7 hidden units fit. Renderers draw a value past
``shown`` as its end, and the fit report measures what they draw.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import WeightsError


@dataclass(frozen=True)
class FaceParam:
    """One face parameter: ``name`` as used in teaching and weights files, its unit, range,
    the value it is drawn at when a model does not set it, the action units it stands for, and
    the part of its range that changes the face (``shown``; all of it unless said): a renderer
    draws a value past ``shown`` as its end."""

    name: str
    unit: str
    lo: float
    hi: float
    meaning: str
    rest: float = 0.0
    au: str = ""
    shown: tuple[float, float] | None = None

    @property
    def drawn(self) -> tuple[float, float]:
        """The values that change the face: ``shown``, or the whole range."""
        return self.shown if self.shown is not None else (self.lo, self.hi)


V1_PARAMS: tuple[FaceParam, ...] = (
    FaceParam("eye_width", "head radii", 0.06, 0.20,
              "horizontal semi-axis of each eye ellipsoid", 0.12),
    FaceParam("eye_height", "head radii", 0.02, 0.24,
              "vertical semi-axis of each eye ellipsoid (small = squint, large = wide open)", 0.10),
    FaceParam("brow_offset", "head radii", -0.12, 0.16,
              "vertical shift of both brows from their rest line; up is positive"),
    FaceParam("brow_angle", "degrees", -35.0, 35.0,
              "tilt of each brow; positive raises the inner ends (worry), negative lowers "
              "them (anger)"),
    FaceParam("mouth_offset", "head radii", -0.12, 0.12,
              "vertical shift of the mouth centre from its rest line; up is positive"),
    FaceParam("mouth_angle", "degrees", -40.0, 40.0,
              "angle of each mouth half from horizontal; positive lifts the corners (smile), "
              "negative drops them (a frown like 'he')"),
)

V2_PARAMS: tuple[FaceParam, ...] = (
    FaceParam("eye_width", "head radii", 0.06, 0.20,
              "horizontal semi-axis of each eye oval", 0.12, "-"),
    FaceParam("eye_height", "head radii", 0.04, 0.24,
              "vertical semi-axis of each eye oval, the eye as open as its lids let it be",
              0.12, "AU 5 (larger)"),
    FaceParam("upper_lid", "eye semi-axes", -1.5, 1.5,
              "the upper lid's edge over the eye centre: 1 (or more) at the oval's top, no lid "
              "showing; 0 half closed; -1 (or less) closed, a line", 0.9,
              "AU 5 up; AU 7, 43 down", (-1.0, 1.0)),
    FaceParam("lid_angle", "degrees", -30.0, 30.0,
              "tilt of the upper lid's edge: positive lowers its outer end (sad), negative its "
              "inner end (a glare)", 0.0, "AU 1+4 (+), AU 4+7 (-)"),
    FaceParam("lower_lid", "eye semi-axes", -2.4, 0.8,
              "the lower lid's edge at the eye centre: -1 (or less) at the oval's bottom; "
              "higher pushes it up as a curve (smiling eyes, a squint)", -1.0, "AU 6, 7",
              (-1.0, 0.8)),
    FaceParam("brow_inner", "head radii", -0.18, 0.20,
              "vertical shift of each brow's inner end; up is positive", 0.0,
              "AU 1 (up), AU 4 (down)"),
    FaceParam("brow_outer", "head radii", -0.18, 0.20,
              "vertical shift of each brow's outer end; up is positive", 0.0, "AU 2 (up)"),
    FaceParam("mouth_width", "head radii", 0.08, 0.40,
              "half the mouth's width, centre to corner", 0.24,
              "AU 20 (wider), AU 12 (wider), AU 18, 23 (narrower)"),
    FaceParam("mouth_curve", "head radii", -0.20, 0.20,
              "height of the corners over the mouth's centre: the lip line is a parabola "
              "through them (positive = smile)", 0.0, "AU 12 (+), AU 15 (-)"),
    FaceParam("mouth_open", "head radii", -0.2, 0.30,
              "depth of the dark opening below the lip line (the jaw dropped); 0 or less: "
              "closed", 0.0, "AU 25, 26, 27", (0.0, 0.30)),
    FaceParam("upper_lip", "head radii", -0.15, 0.16,
              "height of the opening above the lip line (the upper lip raised); 0 or less: "
              "none", 0.0, "AU 10 (and 25)", (0.0, 0.16)),
    FaceParam("nose_wrinkle", "fraction", -0.8, 1.2,
              "wrinkles across the nose root: 0 (or less) none, 1 deep", 0.0, "AU 9",
              (0.0, 1.0)),
)

FACE_PARAMS = V1_PARAMS              # the seed's six, as every version-1 file has them
PARAM_NAMES: tuple[str, ...] = tuple(p.name for p in V1_PARAMS)
N_PARAMS = len(V1_PARAMS)
V2_NAMES: tuple[str, ...] = tuple(p.name for p in V2_PARAMS)
N_V2 = len(V2_PARAMS)
FACES = {1: V1_PARAMS, 2: V2_PARAMS}

NAME_RE = re.compile(r"[a-z][a-z0-9_]{0,31}")
MAX_TABLE = 32

F32 = NDArray[np.float32]


@dataclass(frozen=True)
class ParamTable:
    """What a model's outputs are: parameter names of one face, in output order, with ranges.

    ``lo`` and ``hi`` are float32 values (as a weights file stores them). ``face`` is 1 or 2:
    the face whose vocabulary every name belongs to. Construction validates: a table that
    cannot be drawn cannot be built.
    """

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    face: int = field(init=False)

    def __post_init__(self) -> None:
        if not 1 <= len(self.names) <= MAX_TABLE or len(self.lo) != len(self.names) \
                or len(self.hi) != len(self.names):
            raise WeightsError(f"a parameter table lists 1 to {MAX_TABLE} parameters, each "
                               "with a range")
        if len(set(self.names)) != len(self.names):
            raise WeightsError("a parameter table names a parameter twice")
        bad = [n for n in self.names if not NAME_RE.fullmatch(n)]
        if bad:
            raise WeightsError(f"parameter name {bad[0]!r} is not [a-z][a-z0-9_]*, 1 to 32 bytes")
        face = next((f for f, vocab in FACES.items()
                     if set(self.names) <= {p.name for p in vocab}), 0)
        if not face:
            known = set(V1_PARAMS + V2_PARAMS)
            unknown = [n for n in self.names if n not in {p.name for p in known}]
            if unknown:
                raise WeightsError(f"parameter {unknown[0]!r} is not one this client draws")
            raise WeightsError("a parameter table mixes the v1 face's parameters with the v2 "
                               "face's")
        object.__setattr__(self, "face", face)
        vocab = {p.name: p for p in FACES[face]}
        for name, lo, hi in zip(self.names, self.lo, self.hi, strict=True):
            p = vocab[name]
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise WeightsError(f"parameter {name!r}: its range must be finite, lo < hi")
            if lo < f32(p.lo) or hi > f32(p.hi):
                raise WeightsError(f"parameter {name!r}: range [{lo:g}, {hi:g}] is outside "
                                   f"the drawable [{p.lo:g}, {p.hi:g}] {p.unit}")

    @classmethod
    def of(cls, params: tuple[FaceParam, ...]) -> ParamTable:
        """The table of ``params`` over their full ranges (float32)."""
        return cls(tuple(p.name for p in params), tuple(f32(p.lo) for p in params),
                   tuple(f32(p.hi) for p in params))

    @property
    def is_v1(self) -> bool:
        """The table every version-1 weights file has (the seed's six, in order)."""
        return self == V1_TABLE

    def __len__(self) -> int:
        return len(self.names)

    def normalise(self, physical: NDArray[np.floating]) -> NDArray[np.float64]:
        """Physical values ``(..., len)`` in table order to [0, 1] (not clipped). The v1 table
        over the decimal ranges, as the seed's sets were always trained; others over the
        float32 ranges their files store."""
        if self.is_v1:
            return normalise(physical)
        lo = np.array(self.lo, dtype=np.float64)
        out: NDArray[np.float64] = (np.asarray(physical, dtype=np.float64) - lo) / (
            np.array(self.hi, dtype=np.float64) - lo)
        return out

    def denormalise(self, normalised: NDArray[np.floating]) -> F32:
        """Normalised values ``(..., len)`` in [0, 1] to physical units, float32."""
        if self.is_v1:
            return denormalise(normalised)
        lo = np.array(self.lo, dtype=np.float32)
        span = np.array(self.hi, dtype=np.float32) - lo
        out = np.asarray(normalised, dtype=np.float32) * span
        out += lo
        return out

    def as_drawn(self, normalised: NDArray[np.floating]) -> NDArray[np.float64]:
        """Normalised values ``(..., len)`` clipped to what each parameter's ``shown`` range
        draws (unchanged for a parameter that has none): the values a renderer tells apart."""
        vocab = {p.name: p for p in FACES[self.face]}
        out = np.array(normalised, dtype=np.float64)
        for j, (name, lo, hi) in enumerate(zip(self.names, self.lo, self.hi, strict=True)):
            shown = vocab[name].shown
            if shown is not None:
                out[..., j] = np.clip(out[..., j], (shown[0] - lo) / (hi - lo),
                                      (shown[1] - lo) / (hi - lo))
        return out

    def face_rows(self, physical: NDArray[np.floating]) -> F32:
        """Physical values ``(N, len)`` in table order -> the face's rows, every parameter of
        ``FACES[face]`` in its order, ``rest`` where the table leaves one out: ``(N, 6)`` for
        face v1, ``(N, 12)`` for v2. What renderers draw."""
        vocab = FACES[self.face]
        phys = np.asarray(physical, dtype=np.float32)
        if tuple(p.name for p in vocab) == self.names:
            return phys
        out = np.empty((len(phys), len(vocab)), dtype=np.float32)
        for j, p in enumerate(vocab):
            out[:, j] = phys[:, self.names.index(p.name)] if p.name in self.names else p.rest
        return out


def f32(v: float) -> float:
    """``v`` rounded to float32, as a Python float."""
    return float(np.float32(v))


V1_TABLE = ParamTable.of(V1_PARAMS)
V2_TABLE = ParamTable.of(V2_PARAMS)

_LO = np.array([p.lo for p in V1_PARAMS], dtype=np.float64)
_SPAN = np.array([p.hi - p.lo for p in V1_PARAMS], dtype=np.float64)
_LO32, _SPAN32 = _LO.astype(np.float32), _SPAN.astype(np.float32)


def normalise(physical: NDArray[np.floating]) -> NDArray[np.float64]:
    """Physical v1 values ``(..., 6)`` to [0, 1] per parameter (not clipped)."""
    return (np.asarray(physical, dtype=np.float64) - _LO) / _SPAN


def denormalise(normalised: NDArray[np.floating]) -> NDArray[np.float32]:
    """Normalised v1 values ``(..., 6)`` in [0, 1] to physical units, float32."""
    out = np.asarray(normalised, dtype=np.float32) * _SPAN32
    out += _LO32
    return out
