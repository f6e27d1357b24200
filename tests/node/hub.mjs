// Real things for the Node tests: an emolink hub (the Python package, as a child process on
// 127.0.0.1), Python Sender/Receiver peers (peer.py), tokens from `emolink token`, and a TCP
// proxy that can stop forwarding (a link that goes silent without closing).
import { execFileSync, spawn } from "node:child_process";
import { existsSync } from "node:fs";
import net from "node:net";
import path from "node:path";
import { createInterface } from "node:readline";
import { fileURLToPath } from "node:url";

const HERE = path.dirname(fileURLToPath(import.meta.url));
export const ROOT = path.resolve(HERE, "..", "..");
const VENV = path.join(ROOT, ".venv", "bin", "python");
export const PYTHON = process.env.EMOLINK_PYTHON || (existsSync(VENV) ? VENV : "python3");
export const SECRET = "a-node-test-secret-that-is-long-enough-0123456789";

// Poll `cond` every 20 ms until truthy; reject after `timeout` ms.
export async function until(cond, timeout = 5000, what = "condition") {
  const t0 = Date.now();
  for (;;) {
    const v = await cond();
    if (v) return v;
    if (Date.now() - t0 > timeout) throw new Error(`timed out waiting for ${what}`);
    await new Promise((r) => setTimeout(r, 20));
  }
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// `emolink hub` on 127.0.0.1 (port 0: a free one); resolves once it listens.
export async function startHub({ port = 0, secret = null, args = [] } = {}) {
  const env = { ...process.env, PYTHONUNBUFFERED: "1" };
  if (secret) env.EMOLINK_SECRET = secret;
  const proc = spawn(PYTHON, ["-m", "emolink", "hub", "--host", "127.0.0.1", "--port",
    String(port), "--drain-seconds", "0", ...args], { cwd: ROOT, env,
    stdio: ["ignore", "pipe", "pipe"] });
  const log = [];
  proc.stderr.on("data", (d) => log.push(String(d)));
  const lines = createInterface({ input: proc.stdout });
  const listening = await new Promise((resolve, reject) => {
    proc.on("exit", (code) => reject(new Error(`hub exited ${code}: ${log.join("")}`)));
    lines.on("line", (line) => {
      const m = /listening on ws:\/\/127\.0\.0\.1:(\d+)/.exec(line);
      if (m) resolve(Number(m[1]));
    });
  });
  const exited = new Promise((r) => proc.on("exit", r));
  return {
    port: listening, url: `ws://127.0.0.1:${listening}/`, log,
    http: `http://127.0.0.1:${listening}`,
    async stop() { proc.kill("SIGINT"); await exited; },
  };
}

export function mintToken(room, name, role) {
  return execFileSync(PYTHON, ["-m", "emolink", "token", "--room", room, "--name", name,
    "--role", role], { cwd: ROOT, env: { ...process.env, EMOLINK_SECRET: SECRET } })
    .toString().trim();
}

// A Python peer (peer.py): "send URL ROOM NAME X Y" or "receive URL ROOM"; its JSON lines.
export function pythonPeer(...args) {
  const proc = spawn(PYTHON, [path.join(HERE, "peer.py"), ...args], { cwd: ROOT,
    stdio: ["pipe", "pipe", "pipe"] });
  const peer = { lines: [], err: [], last: null };
  proc.stderr.on("data", (d) => peer.err.push(String(d)));
  createInterface({ input: proc.stdout }).on("line", (line) => {
    const v = JSON.parse(line);
    peer.lines.push(v);
    peer.last = v;
  });
  const exited = new Promise((r) => proc.on("exit", r));
  peer.stop = async () => { proc.stdin.end(); await exited; };
  return peer;
}

// A TCP proxy to `port`; `pause()` stops forwarding both ways (the sockets stay open),
// `resume()` goes on. `connections` counts accepted client connections.
export async function startProxy(port) {
  const pairs = new Set();
  const proxy = { paused: false, connections: 0 };
  const server = net.createServer((client) => {
    proxy.connections += 1;
    const upstream = net.connect(port, "127.0.0.1");
    const pair = { client, upstream };
    pairs.add(pair);
    const forward = (from, to) => from.on("data", (d) => { if (!proxy.paused) to.write(d); });
    forward(client, upstream);
    forward(upstream, client);
    const end = () => { client.destroy(); upstream.destroy(); pairs.delete(pair); };
    client.on("close", end); upstream.on("close", end);
    client.on("error", end); upstream.on("error", end);
  });
  await new Promise((r) => server.listen(0, "127.0.0.1", r));
  proxy.port = server.address().port;
  proxy.url = `ws://127.0.0.1:${proxy.port}/`;
  proxy.pause = () => { proxy.paused = true; };
  proxy.resume = () => { proxy.paused = false; };
  proxy.close = () => new Promise((r) => {
    for (const { client, upstream } of pairs) { client.destroy(); upstream.destroy(); }
    server.close(r);
  });
  return proxy;
}
