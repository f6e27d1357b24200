"""The shared emotion model: teaching sets, the d-7-N MLP, training, weights files, model id.

Pure numpy; the only I/O is reading teaching and weights files.
"""

from .emotion_model import DEFAULT_MODEL, EmotionModel
from .mlp import Weights
from .params import (
    FACE_PARAMS,
    FACES,
    N_PARAMS,
    PARAM_NAMES,
    V1_PARAMS,
    V1_TABLE,
    V2_PARAMS,
    V2_TABLE,
    FaceParam,
    ParamTable,
    denormalise,
    normalise,
)
from .teaching import BUILTIN_SETS, DEFAULT_SET, TeachingSet, load_teaching, parse_teaching
from .train import DEFAULT_SEED, FitReport, fit_report, train
from .weights import (
    model_id,
    parse_weights,
    save_weights,
    weights_from_bytes,
    weights_to_bytes,
)

__all__ = [
    "BUILTIN_SETS", "DEFAULT_MODEL", "DEFAULT_SEED", "DEFAULT_SET", "FACES", "FACE_PARAMS",
    "N_PARAMS", "PARAM_NAMES", "V1_PARAMS", "V1_TABLE", "V2_PARAMS", "V2_TABLE", "EmotionModel",
    "FaceParam", "FitReport", "ParamTable", "TeachingSet", "Weights", "denormalise",
    "fit_report", "load_teaching", "model_id", "normalise", "parse_teaching", "parse_weights",
    "save_weights", "train", "weights_from_bytes", "weights_to_bytes",
]
