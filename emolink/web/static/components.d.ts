// Type declarations for components.js: the <emolink-face>, <emolink-map> and <emolink-grid>
// elements (it defines them when imported).
import type { EmotionModel, JoinedDetail, ReasonDetail, Receiver, Sender, StateDetail }
  from "./emolink.js";

export const MAP_PAD_PX: number;

/** <emolink-face point="x,y" [stale]>: one face, no network. */
export class EmolinkFace extends HTMLElement {
  point: number[];
  model: EmotionModel;
}

/** <emolink-map hub room name [token]>: the emotion map; the point goes to the hub. */
export class EmolinkMap extends HTMLElement {
  readonly point: number[];
  readonly sender: Sender | null;
  /** CSS pixels between the element's edge and the map square. */
  readonly pad: number;
  setPoint(point: number[]): void;
}

/** <emolink-grid hub room [token]>: the room's faces with their names. */
export class EmolinkGrid extends HTMLElement {
  readonly receiver: Receiver | null;
  /** Times it drew (it draws only when something changed). */
  readonly draws: number;
}

export function defineElements(registry?: CustomElementRegistry): void;

declare global {
  interface HTMLElementTagNameMap {
    "emolink-face": EmolinkFace;
    "emolink-map": EmolinkMap;
    "emolink-grid": EmolinkGrid;
  }
  interface HTMLElementEventMap {
    "emolink-state": CustomEvent<StateDetail>;
    "emolink-joined": CustomEvent<JoinedDetail>;
    "emolink-refused": CustomEvent<ReasonDetail>;
    "emolink-stalled": CustomEvent<ReasonDetail>;
    "emolink-point": CustomEvent<{ point: number[] }>;
    /** A bad attribute (the element did not start): the message says which. */
    "emolink-error": CustomEvent<ReasonDetail>;
  }
}
