// Type declarations for emolink.js, the emolink module (checked by tsc --noEmit in the tests).

/** A connection's state: the states of the `state` event, in the order a life goes; the
 * Python clients' ClientState values (which add "failed": an exception inside the client). */
export type LinkState = "connecting" | "joined" | "stalled" | "backoff" | "refused" | "closed";

/** What a Sender and a Receiver are made with. */
export interface LinkOptions {
  /** The hub: http(s):// or ws(s)://, or a list (hubs of a cluster, tried in turn). */
  hub: string | string[];
  /** The room, 1-64 bytes of UTF-8. */
  room: string;
  /** The token of a private hub (it decides the room, the name and the roles). */
  token?: string | null;
  /** A WebSocket constructor where there is no global one (Node 20: the `ws` package's). */
  WebSocket?: unknown;
  /** Seconds of silence before the link counts as stalled (default 3). */
  stallAfter?: number;
  /** Seconds of silence before it is dropped and made again (default 5, > stallAfter). */
  reconnectAfter?: number;
  /** "on" (default: the hub sends something every second); "auto": watch once the hub shows it keeps quiet links alive; "off". */
  liveness?: "auto" | "on" | "off";
  /** A Sender's resume secret, which keeps its participant id across a lost connection:
   * "tab" (default in a browser: in memory, and in this tab's sessionStorage only while the
   * page is hidden or reloading), "memory" (default in Node), "off". */
  resume?: "tab" | "memory" | "off";
}

export interface SenderOptions extends LinkOptions {
  /** The participant's name: 1-64 bytes of UTF-8, no invisible or direction-changing
   * characters (protocol.md, HELLO); the constructor throws a RangeError otherwise. */
  name: string;
}

export interface ReceiverOptions extends LinkOptions {
  /** The viewer's name (default "web viewer"). */
  name?: string;
}

export interface StateDetail { state: LinkState; reason: string }
export interface JoinedDetail {
  participantId: number; dims: 2 | 3; modelId: string;
  /** The hub gave this participant its old id back: viewers saw no leave. */
  resumed: boolean;
}
export interface ReasonDetail { reason: string }
export interface PersonDetail { id: number; name: string }
export interface PointDetail { id: number; point: number[] }

/** One participant as a Receiver knows it. */
export interface Participant {
  id: number;
  name: string;
  /** Coordinates in [-1, 1], as the hub has them (quantised to steps of 1/127). */
  point: number[];
  stale: boolean;
}

interface LinkEvents {
  state: CustomEvent<StateDetail>;
  joined: CustomEvent<JoinedDetail>;
  stalled: CustomEvent<ReasonDetail>;
  refused: CustomEvent<ReasonDetail>;
  closed: CustomEvent<ReasonDetail>;
  error: CustomEvent<ReasonDetail>;
  model: CustomEvent<{ model: EmotionModel }>;
}

interface ReceiverEvents extends LinkEvents {
  join: CustomEvent<PersonDetail>;
  leave: CustomEvent<PersonDetail>;
  point: CustomEvent<PointDetail>;
  stale: CustomEvent<{ id: number }>;
  watchers: CustomEvent<{ watchers: number }>;
  frame: CustomEvent<{ frame: unknown }>;
}

declare class Link<Events> extends EventTarget {
  readonly room: string;
  readonly name: string;
  readonly state: LinkState;
  /** The last refusal or close, in words. */
  readonly reason: string;
  /** This connection's id in the room (0 without the send role), null until joined. */
  readonly participantId: number | null;
  readonly dims: 2 | 3 | null;
  /** The room's model, once known. */
  readonly model: EmotionModel | null;
  addEventListener<K extends keyof Events>(type: K,
    listener: (ev: Events[K]) => void, options?: boolean | AddEventListenerOptions): void;
  addEventListener(type: string, listener: EventListenerOrEventListenerObject | null,
    options?: boolean | AddEventListenerOptions): void;
  /** Leave the room (a Sender sends its latest point first). */
  close(): void;
}

/** A participant: its point goes to the hub at most 10 times a second, the latest always. */
export class Sender extends Link<LinkEvents> {
  constructor(options: SenderOptions);
  /** The latest point set, clamped to [-1, 1]. */
  readonly point: number[] | null;
  readonly pointsSent: number;
  /** [x, y] or [x, y, z], each in [-1, 1] (clamped); any rate. */
  setPoint(point: number[]): void;
  /** The room's model, for a preview of one's own face. */
  loadModel(): Promise<EmotionModel>;
}

/** A viewer of a room: the participants as a table and as events. */
export class Receiver extends Link<ReceiverEvents> {
  constructor(options: ReceiverOptions);
  readonly watchers: number;
  /** Everyone in the room, in join order. */
  participants(): Participant[];
  get(id: number): Participant | null;
}

/** One output of a model: a face parameter's name and the range the output spans. */
export interface TableEntry { readonly name: string; readonly lo: number; readonly hi: number }

/** The MLP from a weights file (protocol.md, Models): points (n x dims) to face parameters. */
export class EmotionModel {
  constructor(weights: Uint8Array, expectId?: string | null);
  readonly id: string;
  readonly dims: 2 | 3;
  /** The face it draws: 1, the seed's six parameters, or 2, the v2 face's twelve. */
  readonly face: 1 | 2;
  /** The network's outputs, in order (a version-1 file's is the v1 six). */
  readonly table: ReadonlyArray<TableEntry>;
  readonly outputs: number;
  /** Parameters per face row: 6 (face 1) or 12 (face 2). */
  readonly width: 6 | 12;
  /** Points (n * dims, row-major) to the outputs in [0, 1] (n * outputs). */
  normalised(points: ArrayLike<number>, n: number, out?: Float32Array): Float32Array;
  /** Points to the face's rows in physical units (n * width), what drawFace draws. */
  physical(points: ArrayLike<number>, n: number, out?: Float32Array): Float32Array;
}

export class WeightsError extends Error {}
export class ProtocolError extends Error {}

/** The model every hub runs unless told otherwise (paper-v2: the paper's map, v2 faces). */
export function defaultModel(): EmotionModel;
/** The id of a weights file (12 hex digits of its SHA-256). */
export function modelId(weights: Uint8Array): string;

export interface DrawFaceOptions {
  /** The model a point goes through (default: defaultModel()). */
  model?: EmotionModel | null;
  /** 1 lit, less is dimmed (0.4 for a stale face). */
  brightness?: number;
  /** Canvas 2D even where WebGL works. */
  force2d?: boolean;
}

/** One face filling the canvas: a point [x, y(, z)] or six face parameters. */
export function drawFace(canvas: HTMLCanvasElement, face: ArrayLike<number>,
  options?: DrawFaceOptions): "webgl" | "2d";
/** The canvas needs no more faces (the shared GL context goes when none does). */
export function releaseFace(canvas: HTMLCanvasElement): void;

/** A coordinate in [-1, 1] (clamped) to its wire byte 0..254, and back. */
export function quantise(v: number): number;
export function dequantise(q: number): number;

/** The hub's websocket URL and its http(s) origin for an address given either way. */
export function websocketUrl(hub: string): string;
export function httpBase(hub: string): string;
/** The claims of a token (room, name, role, exp), unchecked; null if it is not a JWT. */
export function tokenClaims(token: string): Record<string, unknown> | null;

export const VERSION: 1;
export const ROLE_SEND: 1;
export const ROLE_VIEW: 2;
export const RATE_HZ: number;
export const STALL_AFTER_S: number;
export const RECONNECT_AFTER_S: number;
/** Every LinkState, in the order a life goes (and "failed", the Python clients' seventh). */
export const STATES: ReadonlyArray<LinkState | "failed">;
export const FACE_PARAMS: ReadonlyArray<readonly [string, number, number]>;
export const TEACHING: Record<2 | 3, { name: string; axes: string[];
  faces: Array<[string, number[]]> }>;

/** The low-level connection the classes above are built on (the hub's own pages use it). */
export class HubClient {
  constructor(options: Record<string, unknown>);
  readonly state: LinkState;
  start(): this;
  setPoint(coords: number[]): void;
  close(): void;
}
export class RoomTable {
  constructor(dims?: 2 | 3);
}
export function hubUrl(location?: Location): string;
