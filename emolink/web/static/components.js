// Web components on the emolink module, for another site's page, one tag each:
//   <emolink-face point="0.5,-0.2">             one face, no network (the built-in model, or
//                                                the `model` property: a room's EmotionModel)
//   <emolink-map hub=URL room=R name=N token=T>  the emotion map; a click or drag sends the point
//   <emolink-grid hub=URL room=R token=T>        the room's faces with their names
// Each sizes to its box (give it a width and height), follows prefers-reduced-motion (no
// gliding), draws only when something changed, and on removal closes its socket and gives back
// its GL context. Events on the element (bubbling, composed): "emolink-state" {state, reason},
// "emolink-joined" {participantId}, "emolink-refused" / "emolink-stalled" {reason}, from the
// map "emolink-point" {point}, and "emolink-error" {reason} for an unusable attribute.
import { defaultModel, drawFace, releaseFace } from "./emolink.js";
import { EmolinkElement, FIRST_STEP_S, parsePoint, reducedMotion, STALE_BRIGHTNESS }
  from "./element.js";
import { EmolinkGrid } from "./grid-element.js";
import { EmolinkMap, MAP_PAD_PX } from "./map-element.js";

export { EmolinkGrid, EmolinkMap, MAP_PAD_PX };

// <emolink-face point="x,y" [stale]>: the `point` property takes an array too; `model` a room's
// EmotionModel (default: the built-in one). The face glides to a new point unless the user
// asked for reduced motion.
export class EmolinkFace extends EmolinkElement {
  static observedAttributes = ["point", "stale"];

  constructor() {
    super();
    this.canvas = document.createElement("canvas");
    this.canvas.setAttribute("part", "face");
    this.root.append(this.canvas);
    this.target = [0, 0];
    this.shown = null;
    this.modelValue = null;
    this.last = 0;
  }

  attributeChangedCallback(name) {
    if (name === "point") {
      const p = parsePoint(this.getAttribute("point"));
      if (p) this.target = p;
    }
    this.redraw();
  }

  get point() { return this.target.slice(); }
  set point(p) {
    this.target = Array.from(p, Number);
    this.redraw();
  }

  get model() { return this.modelValue || defaultModel(); }
  set model(m) {
    this.modelValue = m;
    this.shown = null;
    this.redraw();
  }

  start() {}
  stop() { releaseFace(this.canvas); }

  draw(now) {
    this.fit(this.canvas);
    const model = this.model;
    const target = [...this.target, 0, 0].slice(0, model.dims).map((v) =>
      Math.min(1, Math.max(-1, v)));
    const dt = this.last ? Math.min((now - this.last) / 1000, 1) : FIRST_STEP_S;
    this.last = now;
    if (this.shown === null || this.shown.length !== target.length || reducedMotion()) {
      this.shown = target.slice();
    } else {
      const alpha = 1 - Math.exp(-dt / 0.08);
      this.shown = this.shown.map((v, i) => v + (target[i] - v) * alpha);
    }
    drawFace(this.canvas, this.shown, { model,
      brightness: this.hasAttribute("stale") ? STALE_BRIGHTNESS : 1 });
    const moving = this.shown.some((v, i) => Math.abs(v - target[i]) > 1e-3);
    if (moving) this.redraw();
    else this.last = 0;
  }
}

export function defineElements(registry = customElements) {
  for (const [tag, cls] of [["emolink-face", EmolinkFace], ["emolink-map", EmolinkMap],
    ["emolink-grid", EmolinkGrid]]) {
    if (!registry.get(tag)) registry.define(tag, cls);
  }
}

defineElements();
