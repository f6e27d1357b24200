// The shell around the client core (client.js's HubClient, under Sender and Receiver) against
// scripted hubs and a real one: what the core decides reaches the socket. A hung join is cut,
// an ERROR after WELCOME other than AUTH ends nothing, a refused handshake or a bad URL is
// final, a hub older than HELLO's options gets the short HELLO, and a sender keeps its id
// through a stall (its resume secret), with the `joined` event saying so.
import assert from "node:assert/strict";
import http from "node:http";
import net from "node:net";
import { after, test } from "node:test";
import { WebSocket, WebSocketServer } from "ws";
import { pythonPeer, sleep, startHub, startProxy, until } from "./hub.mjs";
import { decode, encode, Float64 } from "../../emolink/web/static/msgpack.js";
import { defaultModel, HubClient, Receiver, ROLE_VIEW, Sender } from
  "../../emolink/web/static/emolink.js";

const open = [];
function link(Kind, opts) {
  const l = new Kind({ WebSocket, ...opts });
  open.push(l);
  return l;
}
after(() => { for (const l of open) l.close(); });

const welcome = (options) => encode([16, 1, 7, 5, defaultModel().id, 2, new Float64(20.0),
  new Float64(12.0), ...(options ? [options] : [])]);

// A websocket peer on 127.0.0.1 whose `answer(ws, hello, n)` plays the hub.
async function scripted(answer) {
  const server = new WebSocketServer({ host: "127.0.0.1", port: 0 });
  await new Promise((r) => server.on("listening", r));
  const hellos = [];
  server.on("connection", (ws) => {
    ws.once("message", (data) => {
      const hello = decode(new Uint8Array(data));
      hellos.push(hello);
      answer(ws, hello, hellos.length);
    });
  });
  return { url: `ws://127.0.0.1:${server.address().port}/`, hellos,
    async close() {
      for (const c of server.clients) c.terminate();
      await new Promise((r) => server.close(r));
    } };
}

test("a join that hangs (the upgrade never answered) is cut and tried again", async () => {
  let accepted = 0;
  const sockets = [];
  const server = net.createServer((s) => { accepted += 1; sockets.push(s); });
  await new Promise((r) => server.listen(0, "127.0.0.1", r));
  try {
    const me = link(Sender, { hub: `ws://127.0.0.1:${server.address().port}/`, room: "h",
      name: "Hung", stallAfter: 0.4, reconnectAfter: 0.8 });
    await until(() => accepted >= 3, 5000, "a third attempt");
    assert.ok(me.state === "connecting" || me.state === "backoff", me.state);
    assert.ok(me.client.stallCuts >= 2, `${me.client.stallCuts} cuts`);
    assert.match(me.reason, /no answer from the hub/);
  } finally {
    for (const s of sockets) s.destroy();
    await new Promise((r) => server.close(r));
  }
});

test("an ERROR after WELCOME other than AUTH ends nothing; the close after it is retried",
  async () => {
    // WELCOME, then BAD_FIELD (a point of the wrong length, say), then the hub goes (1011).
    const hub = await scripted((ws, hello, n) => {
      ws.send(welcome(null));
      if (n === 1) {
        ws.send(encode([20, 3, "POINT has the wrong number of coordinates"]));
        setTimeout(() => ws.close(1011), 100);
      }
    });
    try {
      const me = link(Sender, { hub: hub.url, room: "e", name: "Err" });
      await until(() => hub.hellos.length === 2, 5000, "a second attempt");
      await until(() => me.state === "joined", 2000, "joined again");
      assert.equal(me.client.reconnects, 1);
    } finally {
      await hub.close();
    }
  });

test("ERROR AUTH after WELCOME (the token used by a newer connection) is final at once",
  async () => {
    const hub = await scripted((ws) => {
      ws.send(welcome(null));
      setTimeout(() => ws.send(encode([20, 8, "replaced by a newer connection with this token"])),
        100);
    });
    try {
      const me = link(Sender, { hub: hub.url, room: "a", name: "Tab" });
      await until(() => me.state === "refused", 3000, "refused");
      assert.match(me.reason, /opened somewhere else/);
      await sleep(800);
      assert.equal(hub.hellos.length, 1);
    } finally {
      await hub.close();
    }
  });

test("a handshake refused with HTTP 404 or a bad URL is final (Node sees the status)",
  async () => {
    let requests = 0;
    const server = http.createServer((req, res) => { requests += 1; res.writeHead(404); res.end(); });
    server.on("upgrade", (req, socket) => {
      requests += 1;
      socket.end("HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\n\r\n");
    });
    await new Promise((r) => server.listen(0, "127.0.0.1", r));
    try {
      const me = link(Receiver, { hub: `ws://127.0.0.1:${server.address().port}/`, room: "x" });
      await until(() => me.state === "refused", 3000, "refused");
      assert.match(me.reason, /HTTP 404/);
      await sleep(800);
      assert.equal(requests, 1);
      const states = [];
      const bad = new HubClient({ url: "this is no url", room: "x", name: "n", roles: ROLE_VIEW,
        WebSocket, onState: (c) => states.push(c.state) });
      bad.start();
      await sleep(600);
      assert.equal(bad.state, "refused");
      assert.equal(bad.connects, 1);
      assert.match(bad.reason, /bad hub URL/);
      bad.close();
    } finally {
      await new Promise((r) => server.close(r));
    }
  });

test("a hub older than HELLO's options (MALFORMED) gets the 7-element HELLO next", async () => {
  const hub = await scripted((ws, hello) => {
    if (hello.length === 8) {
      ws.send(encode([20, 1, "HELLO must be an array of 7 elements"]));
      ws.close(1002);
    } else {
      ws.send(welcome(null));
      ws.send(encode([17, 1, 1, new Uint8Array(0), [], [], [], 1]));
    }
  });
  try {
    const viewer = link(Receiver, { hub: hub.url, room: "o" });
    const me = link(Sender, { hub: hub.url, room: "o", name: "Old" });
    await until(() => viewer.state === "joined" && me.state === "joined", 5000, "both joined");
    assert.deepEqual(hub.hellos.map((h) => h.length).sort(), [7, 7, 8, 8]);
    assert.equal(viewer.client.reconnects + me.client.reconnects, 2);
  } finally {
    await hub.close();
  }
});

test("a sender asks for a secret, and keeps its id through a stall", async () => {
  const hub = await startHub();
  const proxy = await startProxy(hub.port);
  const py = pythonPeer("receive", hub.url, "k");
  try {
    const me = link(Sender, { hub: proxy.url, room: "k", name: "Kai", stallAfter: 0.5,
      reconnectAfter: 1 });
    const joined = [];
    me.addEventListener("joined", (e) => joined.push(e.detail));
    me.setPoint([0.5, 0.5]);
    await until(() => joined.length === 1, 5000, "joined");
    const pid = joined[0].participantId;
    assert.equal(joined[0].resumed, false);
    assert.equal(me.client.grace, 30);
    await until(() => py.last && py.last.people.some(([id]) => id === pid), 5000, "seen");
    proxy.pause();
    await until(() => me.client.stallCuts === 1, 3000, "cut");
    await sleep(500);
    proxy.resume();
    await until(() => joined.length === 2, 8000, "joined again");
    assert.equal(joined[1].participantId, pid);
    assert.equal(joined[1].resumed, true);
    assert.equal(me.client.resumes, 1);
    await sleep(300);
    // The Python viewer never saw Kai leave: every table it printed has Kai.
    const after = py.lines.slice(py.lines.findIndex((l) => l.people.some(([id]) => id === pid)));
    assert.ok(after.every((l) => l.people.some(([id, n]) => id === pid && n === "Kai")));
  } finally {
    await py.stop();
    await proxy.close();
    await hub.stop();
  }
});

test("in Node the silence is probed: a hub that answers pings but says nothing stays joined",
  async () => {
    // WELCOME and the snapshot, then nothing but pongs (ws answers pings by itself), as a hub
    // without the 1 s heartbeat: the Python clients stay joined on the pongs, and so does this.
    const hub = await scripted((ws) => {
      ws.send(welcome(null));
      ws.send(encode([17, 1, 1, new Uint8Array(0), [], [], [], 1]));
    });
    try {
      const viewer = link(Receiver, { hub: hub.url, room: "p", stallAfter: 2,
        reconnectAfter: 3 });
      await until(() => viewer.state === "joined", 3000, "joined");
      await sleep(4500);                       // past reconnectAfter: pings, pongs, joined
      assert.equal(viewer.state, "joined");
      assert.equal(hub.hellos.length, 1);
      assert.ok(viewer.client.core.probes >= 2, `${viewer.client.core.probes} probes`);
    } finally {
      await hub.close();
    }
  });
