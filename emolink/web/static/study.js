// The recognition study's page (study.html, served by `emolink study run`, never by a hub): one
// face at a time at its size, drawn by the model and renderer every emolink page uses; a word
// (the set's labels or "none of these"); then the face placed on the emotion map (click, tap,
// drag, or the arrow keys; the numbers jump to the labelled faces, Enter goes on). Each answer
// is POSTed back to the server that served the page, which appends it to the researcher's CSV.
// What was shown (the point, the size) is the server's record, not the page's word.
import { faceRecords } from "./geometry.js";
import { label, languageSwitch, localize, num, t, tn } from "./i18n.js";
import { dragToPlace, fitCanvas, MapPicture } from "./mapdraw.js";
import { EmotionModel } from "./model.js";
import { makeRenderer } from "./renderer.js";

export const PAD_PX = 12;            // CSS pixels between the map canvas's edge and its square
export const NUDGE = 0.05;           // an arrow key's step, map units
const EDGE_SLACK = 1.08;             // presses this far past the square still count (clamped)

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const state = { step: "loading", index: -1, trial: null, word: null, point: [0, 0],
  placed: false, sent: 0, error: "", renderer: "", pad: PAD_PX, faceDraws: 0 };
window.emolinkStudy = state;
localize();
languageSwitch($("lang"));
const NONE = "none of these";        // emolink/study/plan.py's NONE: the word the server keeps

async function post(path, body) {
  const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body) });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(data.error || `the study answered ${r.status}`);
  return data;
}

function fail(message) {
  state.error = message;
  const el = $("error");
  el.textContent = message;
  el.hidden = !message;
}

const clamp1 = (v) => Math.min(1, Math.max(-1, v));

async function main() {
  let plan, model;
  try {
    plan = await post("/study/start", {});
    const bytes = new Uint8Array(await (await fetch("/model")).arrayBuffer());
    model = new EmotionModel(bytes);
  } catch (e) {
    $("progress").textContent = t("study.no_start");
    // (Said to a researcher trying the page: it names the command that serves it.)
    fail(t("study.no_start_why", { error: e.message }));
    state.step = "error";
    return;
  }
  const teaching = { name: plan.set, axes: plan.axes, faces: plan.faces };
  // A word as this page shows it: the set's word in the page's language, else its own.
  const shown = (w) => (w === NONE ? t("study.none") : label(plan.set, w));
  const drawn = { ...teaching, faces: plan.faces.map(([w, at]) => [shown(w), at]) };
  const dims = plan.dims;
  const renderer = makeRenderer($("face"), params.get("render") === "2d");
  const faceCanvas = renderer.canvas;
  state.renderer = renderer.kind;
  const picture = new MapPicture($("map"), PAD_PX);
  const mapCanvas = $("map");
  const zInput = $("z");
  $("z-label").hidden = dims !== 3;
  if (dims === 3) $("z-label").firstChild.textContent = `${plan.axes[2]} `;
  $("intro-text").textContent = tn("study.intro", plan.trials.length);
  const biggest = Math.max(...plan.trials.map((t) => t.size));
  document.querySelector(".face-box").style.minHeight = `${biggest + 16}px`;
  document.body.style.setProperty("--face-px", `${biggest}px`);   // the map fits below the box
  const wordsEl = $("words");
  plan.words.forEach((w, i) => {
    const el = document.createElement("label");
    const input = document.createElement("input");
    input.type = "radio"; input.name = "word"; input.value = w; input.id = `word-${i}`;
    el.append(input, document.createTextNode(shown(w)));
    wordsEl.append(el);
  });
  $("progress").textContent = tn("study.count", plan.trials.length);
  $("intro").hidden = false;
  state.step = "intro";
  let shownAt = 0;

  function drawFace() {
    const t = state.trial;
    faceCanvas.style.width = faceCanvas.style.height = `${t.size}px`;
    const [w, h, dpr] = fitCanvas(faceCanvas);
    const r = Math.max(1, Math.min(w, h) / 2 - 2 * dpr);   // the sprite's soft edge inside
    const pts = Float32Array.from(t.point);
    const rec = faceRecords(model.physical(pts, 1), [w / 2, h / 2, r], [1], 1);
    renderer.draw(rec, 1, w, h);
    state.faceDraws += 1;
  }

  function drawMap() {
    picture.draw(drawn, model, state.point, state.placed);
  }

  function setPoint(p) {
    state.point = p.map(clamp1);
    state.placed = true;
    const [x, y] = state.point;
    const z = dims === 3 ? `, ${plan.axes[2]} ${num(state.point[2], 2)}` : "";
    mapCanvas.setAttribute("aria-valuenow", x.toFixed(2));
    mapCanvas.setAttribute("aria-valuetext", t("study.placed", { x: num(x, 2), y: num(y, 2) }) + z);
    if (dims === 3) zInput.value = String(state.point[2]);
    fail("");
    drawMap();
  }

  function show(i) {
    state.index = i;
    state.trial = plan.trials[i];
    state.word = null;
    state.point = new Array(dims).fill(0);
    state.placed = false;
    for (const input of wordsEl.querySelectorAll("input")) input.checked = false;
    wordsEl.hidden = false;
    $("place").hidden = true;
    mapCanvas.setAttribute("aria-valuetext", t("study.not_placed"));
    zInput.value = "0";
    const of = { i: i + 1, n: plan.trials.length };
    $("progress").textContent = t("study.pick", of);
    faceCanvas.setAttribute("aria-label", t("study.face_of", of));
    fail("");
    drawFace();
    shownAt = performance.now();
    state.step = "word";
    wordsEl.querySelector("input").focus();
  }

  $("begin").addEventListener("click", () => {
    $("intro").hidden = true;
    $("trial").hidden = false;
    show(0);
  });

  async function next() {
    if (state.step === "word") {
      const checked = wordsEl.querySelector("input:checked");
      if (!checked) { fail(t("study.pick_first")); return; }
      state.word = checked.value;
      fail("");
      wordsEl.hidden = true;             // the face and the map, together on a phone's screen
      $("place").hidden = false;
      state.step = "place";
      $("progress").textContent = t("study.picked", { i: state.index + 1,
        n: plan.trials.length, word: shown(state.word) });
      drawMap();
      mapCanvas.focus({ preventScroll: true });
      document.querySelector(".face-box").scrollIntoView({ block: "start" });
      return;
    }
    if (state.step !== "place") return;
    if (!state.placed) { fail(t("study.place_first")); return; }
    state.step = "sending";
    try {
      await post("/study/answer", { participant: plan.participant, trial: state.index,
        word: state.word, placed: state.point,
        ms: Math.round(performance.now() - shownAt) });
    } catch (e) {
      state.step = "place";
      fail(t("study.not_saved", { error: e.message }));
      return;
    }
    state.sent += 1;
    if (state.index + 1 < plan.trials.length) {
      show(state.index + 1);
    } else {
      $("trial").hidden = true;
      $("done").hidden = false;
      $("progress").textContent = tn("study.all_done", plan.trials.length);
      state.step = "done";
    }
  }
  $("trial").addEventListener("submit", (ev) => { ev.preventDefault(); next(); });

  function fromPointer(cx, cy) {
    const r = mapCanvas.getBoundingClientRect();
    const x = (cx - r.left - PAD_PX) / (r.width - 2 * PAD_PX) * 2 - 1;
    const y = 1 - (cy - r.top - PAD_PX) / (r.height - 2 * PAD_PX) * 2;
    if (Math.abs(x) > EDGE_SLACK || Math.abs(y) > EDGE_SLACK) return false;
    setPoint([x, y, ...state.point.slice(2)]);
    return true;
  }
  dragToPlace(mapCanvas, () => state.step === "place", fromPointer);
  zInput.addEventListener("input", () => {
    setPoint([state.point[0], state.point[1], Number(zInput.value)]);
  });
  mapCanvas.addEventListener("keydown", (ev) => {
    if (state.step !== "place" || ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const moves = { ArrowLeft: [-NUDGE, 0], ArrowRight: [NUDGE, 0], ArrowUp: [0, NUDGE],
      ArrowDown: [0, -NUDGE] };
    const p = state.point;
    if (ev.key === "Enter") {
      $("trial").requestSubmit();
    } else if (ev.key === " " || ev.key === "0") {
      setPoint(new Array(dims).fill(0));
    } else if (/^[1-9]$/.test(ev.key) && Number(ev.key) <= teaching.faces.length) {
      setPoint([...teaching.faces[Number(ev.key) - 1][1]]);
    } else if (moves[ev.key]) {
      const [dx, dy] = moves[ev.key];
      // Round to the step's grid so keys land on exact values (0.05 steps from the centre).
      setPoint([Math.round((p[0] + dx) / NUDGE) * NUDGE, Math.round((p[1] + dy) / NUDGE) * NUDGE,
        ...p.slice(2)]);
    } else {
      return;
    }
    ev.preventDefault();
  });
  window.addEventListener("resize", () => {
    if (state.trial) drawFace();
    if (state.step === "place") drawMap();
  });
}

main();
