// The lecture's messages in the page's codec (protocol.js): protocol.md's examples of SUBSCRIBE,
// MEMBERS and SUMMARY are what the builders make and what the parser reads.
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import path from "node:path";
import { test } from "node:test";
import { fileURLToPath } from "node:url";
import { membersAsk, parseHub, ProtocolError, subscribe } from "../../emolink/web/static/protocol.js";

const SPEC = path.join(path.dirname(fileURLToPath(import.meta.url)), "..", "..", "protocol.md");

function example(name) {
  const text = readFileSync(SPEC, "utf8");
  const m = new RegExp("Example `" + name + "`[^]*?\\n\\n((?:    [0-9a-f ]+\\n)+)").exec(text);
  return Uint8Array.from(m[1].trim().split(/\s+/).map((h) => parseInt(h, 16)));
}

test("SUBSCRIBE and MEMBERS requests are protocol.md's bytes", () => {
  assert.deepEqual(subscribe({ offset: 0, count: 30 }), example("subscribe"));
  assert.deepEqual(subscribe({ ids: [5, 9] }), example("subscribe_ids"));
  assert.deepEqual(subscribe(), example("subscribe_none"));
  assert.deepEqual(membersAsk(1, 0, 50), example("members_ask"));
  assert.throws(() => subscribe({ count: 1001 }), ProtocolError);
  assert.throws(() => subscribe({ ids: Array.from({ length: 301 }, (_, i) => i + 1) }),
    ProtocolError);
});

test("SUMMARY and MEMBERS parse as protocol.md says", () => {
  const s = parseHub(example("summary"));
  assert.equal(s.type, "summary");
  assert.deepEqual([s.participants, s.quiet, s.active], [31, 1, 30]);
  assert.deepEqual(s.labels, ["happy", "sad"]);
  assert.deepEqual(s.counts, [20, 10]);
  assert.ok(Math.abs(s.mean[0] - 0.181) < 0.001 && Math.abs(s.spread[0] - 60 / 254) < 1e-9);
  assert.equal(s.grid[4 * 8 + 4], 255);
  const m = parseHub(example("members"));
  assert.deepEqual(m, { type: "members", region: 1, offset: 0, total: 2,
    members: [[5, "Aiko"], [9, "Ben"]] });
});
