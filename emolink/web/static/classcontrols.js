// The teacher's hand on the class, in the grid (a host's link only): a click or tap on a face
// opens its menu with "Remove from the class" (confirmed; protocol.md KICK: the student's page
// stops and the hub bars the name; the list view, key L, has the same as a button beside each
// name, for the keyboard), and the header lists those removed, each with "Let back in"
// (NOTICE "readmit"). The hub keeps the list (NOTICE "removed" / "readmitted", to every host's
// connection, again after a reload). The recorded line and the expiry warning are the map's
// (classnotices.js). view.js hands this its messages and a way to find the face under a pointer.
import { bdi, ClassNotices } from "./classnotices.js";
import { t } from "./i18n.js";

// The teacher's words, in the page's language.
export const WORDS = {
  get remove() { return t("control.remove"); },
  get cancel() { return t("control.cancel"); },
  confirm: (name) => t("control.confirm", { name }),
  get removed() { return t("control.removed"); },
  get readmit() { return t("control.readmit"); },
};
const FSI = "\u2068", PDI = "\u2069";

export class ClassControls {
  // header: where the lines go; stage: the faces' box; host: a host's link; client(): the
  // HubClient; faceAt(ev): {id, name} of the face under a pointer event, or null.
  constructor({ header, stage, host, client, faceAt }) {
    this.host = host;
    this.client = client;
    this.faceAt = faceAt;
    const lines = document.createElement("div");      // at the top of the grid, which
    lines.className = "class-lines";                   // starts below them (--class-lines)
    header.append(lines);
    new ResizeObserver(() => {
      const h = lines.offsetHeight;
      document.body.style.setProperty("--class-lines", h ? `${h + 4}px` : "0px");
    }).observe(lines);
    this.notices = new ClassNotices(lines);
    this.removed = [];                  // names the hub says are barred, oldest first
    this.kicks = 0;
    this.list = document.createElement("div");
    this.list.id = "removed";
    this.list.className = "banner removed";
    this.list.setAttribute("role", "region");
    this.list.setAttribute("aria-label", t("control.removed_list"));
    this.list.hidden = true;
    lines.append(this.list);
    this.menu = document.createElement("div");
    this.menu.id = "face-menu";
    this.menu.className = "face-menu";
    this.menu.setAttribute("role", "dialog");
    this.menu.setAttribute("aria-label", t("control.menu"));
    this.menu.hidden = true;
    stage.append(this.menu);
    if (host) {
      stage.addEventListener("click", (ev) => this.open(ev));
      document.addEventListener("keydown", (ev) => {
        if (ev.key === "Escape") this.close();
      });
    }
  }

  // A hub message: the removed list, the recorded line, the expiry warning.
  message(msg) {
    if (this.notices.message(msg)) return;
    if (msg.type === "welcome") {           // a new connection: the hub lists them again
      this.removed = [];
      this.fill();
    }
    if (msg.type !== "notice") return;
    if (msg.kind === "removed" && !this.removed.includes(msg.text)) {
      this.removed.push(msg.text);
      this.fill();
    } else if (msg.kind === "readmitted") {
      this.removed = this.removed.filter((n) => n !== msg.text);
      this.fill();
    }
  }

  fill() {
    this.list.hidden = !this.removed.length;
    const items = this.removed.map((name) => {
      const span = document.createElement("span");
      span.className = "removed-one";
      const button = document.createElement("button");
      button.type = "button";
      button.className = "tool";
      button.textContent = WORDS.readmit;
      button.setAttribute("aria-label", `${WORDS.readmit}: ${name}`);
      button.addEventListener("click", () => {
        const c = this.client();
        if (c) c.notice("readmit", name);
      });
      span.append(bdi(name), " ", button);
      return span;
    });
    this.list.replaceChildren(WORDS.removed, " ", ...items);
  }

  // The menu of the face under a click, or closed when there is none.
  open(ev) {
    if (this.menu.contains(ev.target)) return;
    const face = this.faceAt(ev);
    if (!face) { this.close(); return; }
    const title = document.createElement("div");
    title.className = "face-menu-name";
    title.append(bdi(face.name));
    const remove = document.createElement("button");
    remove.type = "button";
    remove.className = "tool danger";
    remove.id = "face-remove";
    remove.textContent = WORDS.remove;
    remove.addEventListener("click", () => this.remove(face));
    const cancel = document.createElement("button");
    cancel.type = "button";
    cancel.className = "tool";
    cancel.textContent = WORDS.cancel;
    cancel.addEventListener("click", () => this.close());
    this.menu.replaceChildren(title, remove, " ", cancel);
    this.menu.dataset.id = String(face.id);
    const r = this.menu.parentElement.getBoundingClientRect();
    this.menu.style.left = `${Math.max(0, Math.min(ev.clientX - r.left, r.width - 240))}px`;
    this.menu.style.top = `${Math.max(0, Math.min(ev.clientY - r.top, r.height - 90))}px`;
    this.menu.hidden = false;
    remove.focus();
  }

  close() {
    this.menu.hidden = true;
    delete this.menu.dataset.id;
  }

  // The list view's button beside a name: the same confirm and KICK as the face's menu.
  removeButton(id, name) {
    const b = document.createElement("button");
    b.type = "button";
    b.className = "tool danger list-remove";
    b.textContent = "remove";
    b.setAttribute("aria-label", `${WORDS.remove}: ${name}`);
    b.addEventListener("click", () => this.remove({ id, name }));
    return b;
  }

  remove(face) {
    this.close();
    const c = this.client();
    if (!c || !window.confirm(WORDS.confirm(`${FSI}${face.name}${PDI}`))) return;
    if (c.kick(face.id)) this.kicks += 1;
  }
}
