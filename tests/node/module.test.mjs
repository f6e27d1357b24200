// The emolink module (emolink/web/static/emolink.js) in Node 20 against a real hub: join, points
// both ways with the Python Sender and Receiver, reconnect after the hub restarts, a permanent
// refusal surfaced once and not retried (the two-tab case), and a stall after silence.
import assert from "node:assert/strict";
import { createHash } from "node:crypto";
import { readFileSync } from "node:fs";
import path from "node:path";
import { after, test } from "node:test";
import { WebSocket } from "ws";
import { ROOT, SECRET, mintToken, pythonPeer, sleep, startHub, startProxy, until }
  from "./hub.mjs";
import { defaultModel, quantise, Receiver, Sender } from "../../emolink/web/static/emolink.js";

const open = [];
function link(Kind, opts) {
  const l = new Kind({ WebSocket, ...opts });
  open.push(l);
  return l;
}
after(() => { for (const l of open) l.close(); });

const q = (point) => point.map(quantise);

test("the built-in model is the Python package's default, paper-v2.emow", () => {
  const file = readFileSync(path.join(ROOT, "emolink/model/data/paper-v2.emow"));
  const m = defaultModel();
  assert.equal(m.id, createHash("sha256").update(file).digest("hex").slice(0, 12));
  assert.equal(m.dims, 2);
  assert.equal(m.face, 2);
  const again = new (m.constructor)(new Uint8Array(file), m.id);    // same bytes, same id
  assert.deepEqual(Array.from(again.w1), Array.from(m.w1));
});

test("a JS sender reaches a Python receiver and a Python sender a JS receiver", async () => {
  const hub = await startHub();
  const py = pythonPeer("receive", hub.url, "r1");
  const pySend = pythonPeer("send", hub.url, "r1", "Ben", "-1", "0.5");
  try {
    const me = link(Sender, { hub: hub.http, room: "r1", name: "Aiko" });
    const joined = new Promise((r) => me.addEventListener("joined", (e) => r(e.detail)));
    const j = await joined;
    assert.ok(j.participantId >= 1);
    assert.equal(j.modelId, defaultModel().id);
    me.setPoint([0.8, -0.3]);
    await until(() => py.last && py.last.people.some(([id, name, p]) =>
      id === j.participantId && name === "Aiko" && p[0] === q([0.8])[0] &&
      p[1] === q([-0.3])[0]), 8000, "the Python receiver to see Aiko's point");

    const room = link(Receiver, { hub: hub.url, room: "r1" });
    const events = [];
    for (const t of ["join", "point", "leave"]) {
      room.addEventListener(t, (e) => events.push([t, e.detail.id, e.detail.name]));
    }
    await until(() => {
      const ben = room.participants().find((p) => p.name === "Ben");
      return ben && ben.point[0] === -1 && Math.abs(ben.point[1] - 0.5) < 1 / 127;
    }, 8000, "the JS receiver to see Ben's point");
    assert.equal(room.model.id, defaultModel().id);
    const aiko = room.participants().find((p) => p.name === "Aiko");
    assert.deepEqual(q(aiko.point), q([0.8, -0.3]));
    assert.ok(events.some(([t, , n]) => t === "join" && n === "Aiko"));
    me.close();                            // the hub sees the leave; so does the receiver
    await until(() => events.some(([t, , n]) => t === "leave" && n === "Aiko"), 5000,
      "Aiko's leave");
    assert.equal(room.get(j.participantId), null);
  } finally {
    await py.stop();
    await pySend.stop();
    await hub.stop();
  }
});

test("after the hub restarts on its port, the sender is back with its point", async () => {
  let hub = await startHub();
  const port = hub.port;
  const py = pythonPeer("receive", hub.url, "r2");
  const me = link(Sender, { hub: hub.url, room: "r2", name: "Cleo" });
  const states = [];
  me.addEventListener("state", (e) => states.push(e.detail.state));
  me.setPoint([0.25, 0.75]);
  await until(() => me.state === "joined", 5000, "joined");
  await py.stop();
  await hub.stop();
  await until(() => me.state === "backoff", 5000, "the sender to notice");
  hub = await startHub({ port });
  const py2 = pythonPeer("receive", hub.url, "r2");
  try {
    await until(() => py2.last && py2.last.people.some(([, n, p]) => n === "Cleo" &&
      p[0] === quantise(0.25) && p[1] === quantise(0.75)), 15000, "Cleo's point again");
    assert.ok(me.client.connects >= 2);
    assert.ok(states.includes("backoff") && states.at(-1) === "joined");
  } finally {
    await py2.stop();
    await hub.stop();
  }
});

test("a link taken over by a second tab stops: refused once, never retried", async () => {
  const hub = await startHub({ secret: SECRET });
  try {
    const token = mintToken("r3", "Dara", "sender");
    const tab1 = link(Sender, { hub: hub.url, room: "r3", name: "Dara", token });
    const refused = [];
    tab1.addEventListener("refused", (e) => refused.push(e.detail.reason));
    await until(() => tab1.state === "joined", 5000, "tab 1 joined");
    const tab2 = link(Sender, { hub: hub.url, room: "r3", name: "Dara", token });
    await until(() => tab2.state === "joined", 5000, "tab 2 joined");
    await until(() => tab1.state === "refused", 5000, "tab 1 refused");
    const connects1 = tab1.client.connects;
    await sleep(3000);                     // the old client came back within 0.25 s, forever
    assert.equal(tab1.state, "refused");
    assert.equal(tab1.client.connects, connects1);
    assert.equal(tab2.state, "joined");
    assert.equal(tab2.client.connects, 1);
    assert.deepEqual(refused, [tab1.reason]);
    assert.match(tab1.reason, /opened somewhere else/);
  } finally {
    await hub.stop();
  }
});

test("a refused HELLO (a forged token) is surfaced once and not retried", async () => {
  const hub = await startHub({ secret: SECRET });
  try {
    const me = link(Receiver, { hub: hub.url, room: "r4", token: "not.a.token" });
    const refused = [];
    me.addEventListener("refused", (e) => refused.push(e.detail.reason));
    await until(() => me.state === "refused", 5000, "refused");
    await sleep(1500);
    assert.equal(me.client.connects, 1);
    assert.equal(refused.length, 1);
    assert.match(refused[0], /not allowed/);
  } finally {
    await hub.stop();
  }
});

test("a silent link is stalled after stallAfter and made again after reconnectAfter",
  async () => {
    const hub = await startHub();
    const proxy = await startProxy(hub.port);
    const ben = pythonPeer("send", hub.url, "r5", "Ben", "0.5", "0.5");
    try {
      // A viewer of a room that changes: FRAMEs keep coming (the hub's keepalive is not
      // needed for that), until the proxy stops forwarding.
      const room = link(Receiver, { hub: proxy.url, room: "r5", liveness: "on",
        stallAfter: 1, reconnectAfter: 2 });
      const seen = [];
      let stalledAfter = null;
      room.addEventListener("joined", () => seen.push("joined"));
      room.addEventListener("stalled", () => {
        seen.push("stalled");
        stalledAfter = performance.now() / 1000 - room.client.core.lastHeard;
      });
      await until(() => room.participants().some((p) => p.name === "Ben"), 8000, "Ben");
      const moving = pythonPeer("send", hub.url, "r5", "Mover", "0", "0");
      await until(() => room.participants().some((p) => p.name === "Mover"), 8000, "Mover");
      // Mover sits still now (its refresh every 5 s makes no FRAME): today's hub sends nothing
      // more, so the silence is the proxy's, and with the hub's keepalive it starts at the
      // pause.
      proxy.pause();
      const silentFrom = room.client.core.lastHeard;
      await until(() => room.state === "stalled", 3000, "stalled");
      await until(() => room.client.stallCuts === 1, 4000, "the drop");
      const droppedAfter = performance.now() / 1000 - silentFrom;
      proxy.resume();
      await until(() => room.state === "joined" && proxy.connections >= 2, 4000,
        "joined again");
      assert.ok(stalledAfter >= 1 && stalledAfter < 1.5, `stalled after ${stalledAfter} s`);
      assert.ok(droppedAfter >= 2 && droppedAfter < 2.5, `dropped after ${droppedAfter} s`);
      assert.deepEqual(seen, ["joined", "stalled", "joined"]);
      assert.ok(room.participants().some((p) => p.name === "Mover"));   // a fresh snapshot
      await moving.stop();
    } finally {
      await ben.stop();
      await proxy.close();
      await hub.stop();
    }
  });

test("a still room on the hub is no stall: its 1 s heartbeat keeps both clients hearing", async () => {
  const hub = await startHub();
  try {
    const opts = { hub: hub.url, room: "r6", stallAfter: 1, reconnectAfter: 2 };
    const viewer = link(Receiver, opts);
    const sender = link(Sender, { ...opts, name: "Still" });
    sender.setPoint([0.1, 0.1]);
    await until(() => viewer.state === "joined" && sender.state === "joined", 5000,
      "both joined");
    await until(() => viewer.participants().length === 1, 5000, "Still seen");
    await sleep(3500);                     // still past reconnectAfter: only heartbeats arrive
    assert.equal(viewer.state, "joined");
    assert.equal(sender.state, "joined");
    assert.equal(viewer.client.connects + sender.client.connects, 2);
    assert.equal(viewer.client.keepsAlive && sender.client.keepsAlive, true);
  } finally {
    await hub.stop();
  }
});

test("liveness auto: armed by a hub's keepalives, then its silence is a stall", async () => {
  // A hub that keeps quiet links alive, as the hub's liveness design has it: WELCOME, the
  // snapshot, then an empty FRAME every 200 ms, until `quiet` (then nothing, socket open, and
  // no pong to the client's probe either: a link gone silent, not a hub that only stopped
  // talking, which the probe's pong keeps joined as it does the Python clients).
  const { WebSocketServer } = await import("ws");
  const { encode } = await import("../../emolink/web/static/msgpack.js");
  const server = new WebSocketServer({ host: "127.0.0.1", port: 0, autoPong: false });
  await new Promise((r) => server.on("listening", r));
  let quiet = false;
  let hellos = 0;
  server.on("connection", (ws) => {
    ws.on("message", () => {
      hellos += 1;
      ws.send(encode([16, 1, 7, 0, defaultModel().id, 2, 20.0, 12.0]));
      ws.send(encode([17, 1, 1, new Uint8Array(0), [], [], [], 1]));
      const beat = setInterval(() => {
        if (!quiet) ws.send(encode([17, 2, 0, new Uint8Array(0), [], [], [], 1]));
      }, 200);
      ws.on("close", () => clearInterval(beat));
    });
  });
  try {
    const url = `ws://127.0.0.1:${server.address().port}/`;
    const viewer = link(Receiver, { hub: url, room: "r7", stallAfter: 1, reconnectAfter: 2,
      liveness: "auto" });
    await until(() => viewer.client.keepsAlive, 3000, "armed");
    assert.equal(viewer.state, "joined");
    quiet = true;
    await until(() => viewer.state === "stalled", 2500, "stalled");
    await until(() => hellos === 2, 2500, "a new connection");
    quiet = false;
    await until(() => viewer.state === "joined", 2000, "joined again");
  } finally {
    for (const c of server.clients) c.terminate();
    await new Promise((r) => server.close(r));
  }
});

test("a room on another model: MODEL checked by id, three axes both ways", async () => {
  const hub = await startHub({ args: ["--model", path.join(ROOT,
    "emolink/model/data/ekman3d.emow")] });
  try {
    const room = link(Receiver, { hub: hub.url, room: "r8" });
    const models = [];
    room.addEventListener("model", (e) => models.push(e.detail.model));
    const me = link(Sender, { hub: hub.http, room: "r8", name: "Tri" });
    me.setPoint([0.5, 0.25, -0.75]);
    await until(() => room.participants().some((p) => p.point.length === 3 &&
      p.point.every((v, i) => quantise(v) === quantise([0.5, 0.25, -0.75][i]))), 8000,
    "the 3-axis point");
    assert.equal(room.dims, 3);
    assert.equal(models.length, 1);
    assert.equal(models[0].dims, 3);
    assert.notEqual(models[0].id, defaultModel().id);
    const preview = await me.loadModel();             // the sender's, from /model, by id
    assert.equal(preview.id, models[0].id);
    const face = preview.physical(Float32Array.from([0.5, 0.25, -0.75]), 1);
    assert.equal(face.length, 12);                    // ekman3d draws the v2 face
    assert.equal(preview.face, 2);
    assert.ok(face.every(Number.isFinite));
  } finally {
    await hub.stop();
  }
});

test("a sender sends at most 10 points a second, and the final one", async () => {
  const hub = await startHub();
  const py = pythonPeer("receive", hub.url, "r9");
  try {
    const me = link(Sender, { hub: hub.url, room: "r9", name: "Fast" });
    await until(() => me.state === "joined", 5000, "joined");
    const t0 = performance.now();
    let i = 0;
    while (performance.now() - t0 < 1500) {   // a drag: 300 points in 1.5 s
      me.setPoint([Math.sin(i / 10), Math.cos(i / 10)]);
      i += 1;
      await sleep(5);
    }
    const last = me.point;
    await until(() => py.last && py.last.people.some(([, n, p]) => n === "Fast" &&
      p[0] === quantise(last[0]) && p[1] === quantise(last[1])), 5000, "the final point");
    const seconds = (performance.now() - t0) / 1000;
    assert.ok(i > 100, `${i} points set`);
    assert.ok(me.pointsSent <= 10 * seconds + 2, `${me.pointsSent} sent in ${seconds} s`);
    assert.ok(me.pointsSent >= 8, `${me.pointsSent} sent`);
  } finally {
    await py.stop();
    await hub.stop();
  }
});

test("a viewer asks to be told its rate and keeps what RATE says", async () => {
  // A hub that paces this viewer: WELCOME, the snapshot, then RATE 5 (protocol.md).
  const { WebSocketServer } = await import("ws");
  const { decode, encode, Float64 } = await import("../../emolink/web/static/msgpack.js");
  const server = new WebSocketServer({ host: "127.0.0.1", port: 0 });
  await new Promise((r) => server.on("listening", r));
  const hellos = [];
  server.on("connection", (ws) => {
    ws.on("message", (data) => {
      hellos.push(decode(new Uint8Array(data)));
      ws.send(encode([16, 1, 7, 0, defaultModel().id, 2, new Float64(20.0), new Float64(12.0)]));
      ws.send(encode([17, 1, 1, new Uint8Array(0), [], [], [], 1]));
      ws.send(encode([21, new Float64(5.0)]));
    });
  });
  try {
    const viewer = link(Receiver, { hub: `ws://127.0.0.1:${server.address().port}/`,
      room: "r9" });
    await until(() => viewer.client.framesPerS === 5, 3000, "the rate");
    assert.equal(hellos[0].length, 8);
    assert.equal(hellos[0][7].get("rate"), true);
  } finally {
    for (const c of server.clients) c.terminate();
    await new Promise((r) => server.close(r));
  }
});
