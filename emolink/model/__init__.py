"""The shared emotion model: teaching sets, the d-7-6 MLP, training, weights files, model id.

Pure numpy; the only I/O is reading teaching and weights files.
"""

from .emotion_model import DEFAULT_MODEL, EmotionModel
from .mlp import Weights
from .params import FACE_PARAMS, N_PARAMS, PARAM_NAMES, FaceParam, denormalise, normalise
from .teaching import BUILTIN_SETS, TeachingSet, load_teaching, parse_teaching
from .train import DEFAULT_SEED, FitReport, fit_report, train
from .weights import model_id, save_weights, weights_from_bytes, weights_to_bytes

__all__ = [
    "BUILTIN_SETS", "DEFAULT_MODEL", "DEFAULT_SEED", "FACE_PARAMS", "N_PARAMS", "PARAM_NAMES",
    "EmotionModel", "FaceParam", "FitReport", "TeachingSet", "Weights", "denormalise",
    "fit_report", "load_teaching", "model_id", "normalise", "parse_teaching", "save_weights",
    "train", "weights_from_bytes", "weights_to_bytes",
]
