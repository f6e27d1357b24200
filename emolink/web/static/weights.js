// The built-in model (emolink/model/data/paper.emow, id eacbe0519070) as base64, so a face can be
// drawn with no hub at all; tests check it equals the Python package's file byte for byte.
export const PAPER_ID = "eacbe0519070";
export const PAPER_WEIGHTS_B64 =
  "RU1PVwECBwYb3aq/B2UaP+H1K8DMF8+/5xYfQMU8UkDoUKW/bYjAP1U/uTwN1SFAmCfLv+uBLcDtuFLAu6Onv2VeMkCI" +
  "PG6/QPenvcHiBsAqgJpA9R+MPz9CF0BZGoo+2gBqP6vaVUDiV2ZAoWpMPs8xvz9jCIc/51Dqvz2M4z+3eAHAWCquvJmg" +
  "7j7huJS+bq+oPNpLwL2ecPI+y6muPzqjrT9GlEC/e5jLv+Rrmr4uQBdAOdrXv7gvGsDYKyO/Q0ohwDKwNcD3I56+z9mg" +
  "P6iFbD6yqR2/Rshzvxmdh79h3TY+sfrcP8OlmD+98di9tT0fQH1JDb9iFR2/DKFmvw+3UsDbNxE/LzcdPvWziT7E3iLA" +
  "0McZwFvORr0=";
