// The teaching faces the map labels and the 1-9 keys jump to, by the room's number of axes:
// emolink/model/data/paper.toml (2 axes) and ekman3d.toml (3 axes); tests/test_web_static.py
// checks that these equal the TOML files.
export const TEACHING = {
  2: { name: "paper", axes: ["x", "y"],
    faces: [["happy", [1.0, 1.0]], ["surprise", [-1.0, 1.0]], ["anger", [1.0, -1.0]], ["sadness", [-1.0, -1.0]], ["neutral", [0.0, 0.0]]] },
  3: { name: "ekman3d", axes: ["pleasure", "arousal", "dominance"],
    faces: [["happiness", [0.95, 0.6, 0.45]], ["surprise", [0.5, 0.85, -0.15]], ["anger", [-0.65, 0.75, 0.3]], ["fear", [-0.8, 0.75, -0.55]], ["disgust", [-0.75, 0.45, 0.15]], ["sadness", [-0.8, -0.35, -0.4]], ["neutral", [0.0, 0.0, 0.0]]] },
};
