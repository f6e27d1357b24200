// The example chat: its messages go through its own server (server.py); emolink carries only
// the emotion points. Everything emolink comes from the hub, another origin:
// /app/components.js (the elements) and /app/emolink.js (the Receiver for everyone's faces).
// Open it as /?hub=http://HUB:8765&room=ROOM&name=NAME[&token=T].
const params = new URLSearchParams(window.location.search);
const hub = params.get("hub") || "http://127.0.0.1:8765";
const room = params.get("room") || "class-7b";
const name = params.get("name") || "guest";
const token = params.get("token");

await import(new URL("/app/components.js", hub).href);     // defines <emolink-*>
const { Receiver } = await import(new URL("/app/emolink.js", hub).href);

document.getElementById("where").textContent = `${room} — you are ${name}`;

// My own point: the map element sends it to the hub.
const map = document.createElement("emolink-map");
for (const [k, v] of Object.entries({ room, name, token, hub })) if (v) map.setAttribute(k, v);
document.getElementById("map-slot").append(map);

// Everyone's point: one Receiver; a face per participant in the list and beside each message.
const receiver = new Receiver({ hub, room, token, name: `${name} (chat)` });
window.chat = { receiver, map, shown: 0 };
const people = document.getElementById("people");
const messages = document.getElementById("messages");

function byName(who) {
  return receiver.participants().find((p) => p.name === who) || null;
}

function paint(face, who) {
  const p = byName(who);
  face.model = receiver.model || face.model;
  face.point = p ? p.point : [0, 0];
  face.toggleAttribute("stale", !p || p.stale);
}

function refresh() {
  const list = receiver.participants();
  const key = list.map((p) => `${p.id}:${p.name}`).join("|");
  if (people.dataset.key !== key) {
    people.dataset.key = key;
    people.replaceChildren(...list.map((p) => {
      const li = document.createElement("li");
      const face = document.createElement("emolink-face");
      face.dataset.who = p.name;
      const label = document.createElement("span");
      label.textContent = p.name;
      li.append(face, label);
      return li;
    }));
  }
  for (const face of document.querySelectorAll("emolink-face[data-who]")) {
    paint(face, face.dataset.who);
    face.parentElement.querySelector("span:not(.text)")?.classList
      .toggle("stale", face.hasAttribute("stale"));
  }
}
for (const t of ["frame", "model"]) receiver.addEventListener(t, refresh);

function show(m) {
  const li = document.createElement("li");
  const face = document.createElement("emolink-face");
  face.dataset.who = m.name;
  const body = document.createElement("div");
  const who = document.createElement("div");
  who.className = "who";
  who.textContent = m.name;
  const text = document.createElement("div");
  text.className = "text";
  text.textContent = m.text;
  body.append(who, text);
  li.append(face, body);
  messages.append(li);
  paint(face, m.name);
  messages.scrollTop = messages.scrollHeight;
  window.chat.shown += 1;
}

let after = 0;
async function poll() {
  try {
    const r = await fetch(`/messages?after=${after}`);
    for (const m of await r.json()) { show(m); after = m.n; }
  } catch (e) {
    // the chat server is away: try again at the next poll
  }
  setTimeout(poll, 1000);
}
poll();

document.getElementById("say").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const input = document.getElementById("text");
  const text = input.value.trim();
  if (!text) return;
  input.value = "";
  await fetch("/messages", { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ name, text }) });
});
