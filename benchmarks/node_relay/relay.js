// The relay a chat app might write with the `ws` package: every incoming point goes to every
// viewer of the room as it arrives, one websocket message per point and viewer. A benchmark peer
// for scripts/bench (benchmarks/cluster.py), not part of emolink.
//
// It speaks only what the load generator (benchmarks/rawclient.py) needs: the first message of
// a connection is read as a HELLO (msgpack [type, version, room, name, roles, ...]) and answered
// with a WELCOME-shaped [16, 1, 0, id]; each later message from a sender (a POINT, bin of 2 bytes)
// is forwarded as a FRAME of one record [17, 0, 0, bin(id, q), [], [], [], 0]. No ticks, no
// coalescing, no limits, no backpressure: what the simple design does.
//
// usage: node relay.js PORT   (prints "listening PORT" once ready; PORT 0 picks a free one)
'use strict';
const { WebSocketServer } = require('ws');

const ROLE_SEND = 1;
const viewers = new Set();
let nextId = 0;

// Minimal msgpack reading for HELLO: skip ints and strings, return the value at `index`.
function helloRoles(buf) {
  let at = 1;                                   // past the fixarray header
  const skip = () => {
    const b = buf[at];
    if (b <= 0x7f) { at += 1; return b; }
    if (b >= 0xa0 && b <= 0xbf) { at += 1 + (b & 0x1f); return null; }
    if (b === 0xd9) { at += 2 + buf[at + 1]; return null; }
    if (b === 0xcc) { at += 2; return buf[at - 1]; }
    if (b === 0xcd) { at += 3; return buf.readUInt16BE(at - 2); }
    throw new Error('unexpected HELLO byte ' + b);
  };
  for (let i = 0; i < 4; i++) skip();            // type, version, room, name
  return skip();                                 // roles
}

const wss = new WebSocketServer({ host: '127.0.0.1', port: Number(process.argv[2] || 0),
                                  perMessageDeflate: false, backlog: 4096 });
wss.on('listening', () => console.log('listening ' + wss.address().port));
wss.on('connection', (ws) => {
  let id = 0;
  let hello = false;
  ws.on('message', (data) => {
    if (!hello) {
      hello = true;
      const roles = helloRoles(data);
      if (roles & ROLE_SEND) id = ++nextId & 0xffff;
      else viewers.add(ws);
      ws.send(Buffer.from([0x94, 0x10, 0x01, 0x00, 0xcd, id >> 8, id & 0xff]));
      return;
    }
    if (!id || data.length < 4) return;
    const frame = Buffer.from([0x98, 0x11, 0x00, 0x00, 0xc4, 0x04, id >> 8, id & 0xff,
                               data[2], data[3], 0x90, 0x90, 0x90, 0x00]);
    for (const v of viewers) v.send(frame);
  });
  ws.on('close', () => viewers.delete(ws));
  ws.on('error', () => {});
});
