// The module's type declarations (emolink.d.ts, components.d.ts) under tsc --noEmit --strict,
// with the README's example and a use of the components as a TypeScript program would write it.
import assert from "node:assert/strict";
import { execFileSync } from "node:child_process";
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import os from "node:os";
import path from "node:path";
import { test } from "node:test";
import { ROOT } from "./hub.mjs";

const STATIC = path.join(ROOT, "emolink", "web", "static");
const TSC = path.join(path.dirname(new URL(import.meta.url).pathname), "node_modules",
  "typescript", "bin", "tsc");

function tsc(files) {
  const flags = ["--noEmit", "--strict", "--target", "es2022", "--module", "esnext",
    "--moduleResolution", "bundler", "--lib", "es2022,dom"];
  try {
    execFileSync(process.execPath, [TSC, ...flags, ...files], { encoding: "utf8" });
    return "";
  } catch (e) {
    return e.stdout + e.stderr;
  }
}

function readmeExample() {
  const text = readFileSync(path.join(STATIC, "README.md"), "utf8");
  const m = /```js\n([\s\S]*?)```/.exec(text);
  assert.ok(m, "the README has a js example");
  return m[1];
}

test("the README's example is at most 10 lines and type-checks", () => {
  const code = readmeExample();
  assert.ok(code.trim().split("\n").length <= 10, "a 10-line example");
  const dir = mkdtempSync(path.join(os.tmpdir(), "emolink-tsc-"));
  try {
    const file = path.join(dir, "example.ts");
    writeFileSync(file, code.replace(/from "emolink"/, `from "${STATIC}/emolink.js"`));
    assert.equal(tsc([file]), "");
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

test("the components' declarations type-check, and a wrong use does not", () => {
  const dir = mkdtempSync(path.join(os.tmpdir(), "emolink-tsc-"));
  try {
    const good = path.join(dir, "good.ts");
    writeFileSync(good, `import "${STATIC}/components.js";
import { Sender, type LinkState } from "${STATIC}/emolink.js";
const map = document.createElement("emolink-map");
map.setAttribute("room", "r");
map.addEventListener("emolink-point", (e) => console.log(e.detail.point[0] + 1));
const face = document.createElement("emolink-face");
face.point = [0.5, -0.2];
const s = new Sender({ hub: ["http://a:8765", "http://b:8765"], room: "r", name: "n" });
s.addEventListener("state", (e) => { const st: LinkState = e.detail.state; console.log(st); });
const id: number | null = s.participantId;
console.log(id, map.pad, face.model.dims);
`);
    assert.equal(tsc([good]), "");
    const bad = path.join(dir, "bad.ts");
    writeFileSync(bad, `import { Sender } from "${STATIC}/emolink.js";
const s = new Sender({ hub: "http://a:8765", room: "r" });
s.setPoint("0.5,0.5");
`);
    const out = tsc([bad]);
    assert.match(out, /name/);            // the missing name ...
    assert.match(out, /setPoint|string/); // ... and a point that is a string
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});
