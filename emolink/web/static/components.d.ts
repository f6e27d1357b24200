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

/** What <emolink-map> and <emolink-grid> share: the language they speak, from their `lang`
 * attribute, else the nearest ancestor's (as HTML inherits it), when emolink has it ("en",
 * "ja", "ar"), else the page's choice; `dir` follows. */
export interface EmolinkSpeaking {
  /** The language the element speaks: a catalog's language code. */
  readonly language: string;
}

/** <emolink-map hub room name [token] [lang]>: the emotion map; the point goes to the hub. */
export class EmolinkMap extends HTMLElement implements EmolinkSpeaking {
  readonly language: string;
  readonly point: number[];
  readonly sender: Sender | null;
  /** CSS pixels between the element's edge and the map square. */
  readonly pad: number;
  setPoint(point: number[]): void;
}

/** A large room's page (the grid pages past 300 participants or the hub's full-view limit). */
export interface PageDetail {
  paged: boolean;
  /** The page's first seat in the room's seat order (from 0), and seats on a page. */
  offset: number;
  size: number;
  /** Participants in the room and, of them, quiet (stale): the hub's SUMMARY once paged. */
  total: number;
  quiet: number;
}

/** <emolink-grid hub room [token] [lang]>: the room's faces with their names; a large room a
 * page at a time (PageUp, PageDown, Home, End, the wheel). */
export class EmolinkGrid extends HTMLElement implements EmolinkSpeaking {
  readonly language: string;
  readonly receiver: Receiver | null;
  /** The page shown, and the window of seats the grid holds. */
  readonly paging: PageDetail & { words: string; held: { offset: number; count: number } };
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
    /** <emolink-grid>: the page or the room's counts changed. */
    "emolink-page": CustomEvent<PageDetail>;
    /** A bad attribute (the element did not start): the message says which. */
    "emolink-error": CustomEvent<ReasonDetail>;
  }
}
