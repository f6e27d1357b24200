// Shown points glide toward the latest received points, as emolink/receiver/smoothing.py: each
// frame moves every point a fraction 1 - exp(-dt / tau) of the way, so it never overshoots.
export const DEFAULT_TAU_S = 0.08;

export class Smoother {
  constructor(dims = 2, tau = DEFAULT_TAU_S) {
    this.dims = dims;
    this.tau = tau;
    this.ids = [];
    this.shown = new Float32Array(0);
  }

  // ids (n), targets (n * dims), dt in seconds -> shown points (n * dims). New ids start at
  // their target; ids that left are dropped.
  update(ids, targets, dt) {
    const d = this.dims;
    const same = ids.length === this.ids.length && ids.every((id, i) => id === this.ids[i]);
    if (!same) {
      const rowOf = new Map(this.ids.map((id, i) => [id, i]));
      const shown = Float32Array.from(targets);
      ids.forEach((id, i) => {
        const old = rowOf.get(id);
        if (old !== undefined) {
          for (let k = 0; k < d; k++) shown[i * d + k] = this.shown[old * d + k];
        }
      });
      this.ids = ids.slice();
      this.shown = shown;
    }
    const alpha = 1 - Math.exp(-Math.max(dt, 0) / this.tau);
    for (let i = 0; i < this.shown.length; i++) {
      this.shown[i] += (targets[i] - this.shown[i]) * alpha;
    }
    return this.shown;
  }
}
