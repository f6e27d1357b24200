// The JavaScript client core (emolink/web/static/clientcore.js) runs the cases of
// tests/client_cases.json, which the Python core runs too (tests/test_clientcore.py): one
// client life, the same states, delays, refusals and resume rules in both.
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import path from "node:path";
import { test } from "node:test";
import { ROOT } from "./hub.mjs";
import * as core from "../../emolink/web/static/clientcore.js";

const CASES = JSON.parse(readFileSync(path.join(ROOT, "tests", "client_cases.json"), "utf8"));
const camel = (s) => s.replace(/_([a-z])/g, (_, c) => c.toUpperCase());
const camelKeys = (o) => Object.fromEntries(Object.entries(o).map(([k, v]) => [camel(k), v]));
const bytes = (hex) => Uint8Array.from(hex.match(/../g), (h) => parseInt(h, 16));
const hex = (b) => Array.from(b, (v) => v.toString(16).padStart(2, "0")).join("");

// Each case, and again with each of its `also` endings in place of its first ending.
function expanded(cases) {
  const out = [];
  for (const c of cases) {
    out.push([c.case, c]);
    for (const ending of c.also || []) {
      const again = structuredClone(c);
      again.steps.find((s) => s.do === "ended").ending = ending;
      out.push([`${c.case} [${JSON.stringify(ending)}]`, again]);
    }
  }
  return out;
}

function helloWords(options) {
  if (options === null) return "plain";
  if (!("resume" in options)) return "options";
  return options.resume === null ? "ask" : `present ${hex(options.resume)}`;
}

function welcomeOf(w) {
  const o = w.options === false ? {} : w.options;
  return { participantId: w.id, epoch: w.epoch,
    resume: o.resume === undefined || o.resume === null ? null : bytes(o.resume),
    grace: o.grace === undefined ? null : o.grace, resumed: o.resumed === true };
}

function runCase(c) {
  let r = c.random ?? 0.5;
  const life = new core.ClientCore({ timing: camelKeys(c.timing || {}), random: () => r,
    resume: c.resume === true });
  if (c.secret) life.secret = bytes(c.secret);
  c.steps.forEach((step, i) => {
    r = step.random ?? c.random ?? 0.5;
    const got = {};
    const at = step.at;
    switch (step.do) {
      case "connecting": case "heard": case "joined": life[step.do](at); break;
      case "poll": got.action = life.poll(at); break;
      case "next_poll": got.next_poll = life.nextPoll(); break;
      case "hello": got.hello = helloWords(life.helloOptions()); break;
      case "welcome": got.resumed = life.welcomed(at, welcomeOf(step.welcome)); break;
      case "ended": {
        const e = camelKeys(step.ending || {});
        got.delay = life.ended(at, { reason: "ended", ...e });
        break;
      }
      case "failed": life.failed(step.reason); break;
      case "close": life.close(); break;
      default: throw new Error(`unknown event ${step.do}`);
    }
    for (const [key, want] of Object.entries(step.want || {})) {
      let value = key in got ? got[key] : life[camel(key)];
      if (key === "reason" && value === "") value = null;    // Python's None: no reason
      const where = `step ${i} (${step.do}): ${key} is ${value}, want ${want}`;
      if (typeof want === "number" && typeof value === "number") {
        assert.ok(Math.abs(value - want) <= 1e-12, where);
      } else {
        assert.deepEqual(value, want, where);
      }
    }
  });
}

for (const [name, c] of expanded(CASES.cases)) {
  test(`client case: ${name}`, () => runCase(c));
}

test("the cases name this core's states and constants", () => {
  assert.deepEqual([...core.STATES], CASES.states);
  const k = CASES.constants;
  assert.equal(core.BACKOFF_FIRST_S, k.backoff_first_s);
  assert.equal(core.BACKOFF_MAX_S, k.backoff_max_s);
  assert.equal(core.RESTART_JITTER_S, k.restart_jitter_s);
  assert.equal(core.PROBE_AFTER_S, k.probe_after_s);
  assert.equal(core.STALL_AFTER_S, k.stall_after_s);
  assert.equal(core.RECONNECT_AFTER_S, k.reconnect_after_s);
  assert.deepEqual([...core.PERMANENT_CODES].sort(), [...k.permanent_error_codes].sort());
  assert.deepEqual([...core.PERMANENT_HTTP], k.permanent_http);
  assert.deepEqual([core.NORMAL_CLOSE, core.TAKEN_OVER_REASON], k.taken_over_close);
  assert.deepEqual([core.NORMAL_CLOSE, core.CLASS_ENDED_REASON], k.class_ended_close);
  assert.deepEqual([core.POLICY_CLOSE, core.REMOVED_REASON], k.removed_close);
  assert.equal(core.SERVICE_RESTART, k.service_restart_close);
  assert.equal(core.STALLED_CLOSE, k.stalled_close);
});

test("the cases' bad timings are refused", () => {
  for (const t of CASES.bad_timings) {
    assert.throws(() => core.timing(camelKeys(t)), RangeError, JSON.stringify(t));
  }
});

test("the secret is kept out of sight: not enumerable, not in JSON", () => {
  const life = new core.ClientCore({ resume: true });
  life.welcomed(0, { participantId: 5, epoch: 7, resume: bytes("ab".repeat(16)), grace: 30 });
  assert.equal(hex(life.helloOptions().resume), "ab".repeat(16));
  assert.ok(!JSON.stringify(life).includes("171"));          // 0xab, as JSON would write it
  assert.ok(!Object.keys(life).some((k) => /secret/i.test(k)));
});
