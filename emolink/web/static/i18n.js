// The page's language: its messages (generated from emolink/locale's gettext catalogs by
// `python -m emolink.i18n`: i18n-<lang>.js), plural forms by Intl.PluralRules, and numbers,
// percentages, lists and times by Intl. Which language: the switch on the page (remembered in
// localStorage), else ?lang= in the link, else the browser's own (navigator.languages, what it
// sends as Accept-Language), else English. <html lang> and dir follow it, so a screen reader
// speaks Japanese in Japanese and an Arabic page lays out right to left.
import { DEFAULT, LANGS } from "./i18n-langs.js";
import english from "./i18n-en.js";

export const STORE_KEY = "emolink.lang";
export { LANGS };

// The catalog's language for a tag ("ja-JP" -> "ja"), or null.
export function known(tag) {
  const base = String(tag || "").toLowerCase().split(/[-_]/)[0];
  return Object.hasOwn(LANGS, base) ? base : null;
}

// The language from what was chosen, linked and preferred, in that order (pure).
export function pickLang({ stored = null, link = null, preferred = [] } = {}) {
  for (const tag of [stored, link, ...preferred]) {
    const lang = known(tag);
    if (lang) return lang;
  }
  return DEFAULT;
}

function storedLang() {
  try {
    return globalThis.localStorage ? globalThis.localStorage.getItem(STORE_KEY) : null;
  } catch (e) {
    return null;                       // storage blocked (a sandboxed frame)
  }
}

const inPage = typeof window !== "undefined" && typeof document !== "undefined";
export const LANG = inPage ? pickLang({ stored: storedLang(),
  link: new URLSearchParams(window.location.search).get("lang"),
  preferred: [...(navigator.languages || [navigator.language])] }) : DEFAULT;
export const DIR = LANGS[LANG].dir;
// Digits 0-9 in every language, as the Python side writes them (Babel's default numbering):
// a key to press, a count and a coordinate read alike on the page, the desktop and the report.
export function words(lang, catalog) {
  const plurals = new Intl.PluralRules(lang);
  const numbers = new Map();
  const tag = `${lang}-u-nu-latn`;
  const numberFormat = (options) => {
    const key = JSON.stringify(options);
    if (!numbers.has(key)) numbers.set(key, new Intl.NumberFormat(tag, options));
    return numbers.get(key);
  };
  const w = { lang, dir: LANGS[lang].dir };
  // A number as this language writes it; `digits` after the point (omitted: as it is).
  w.num = (x, digits = null) => numberFormat(digits === null ? {} : {
    minimumFractionDigits: digits, maximumFractionDigits: digits }).format(x);
  // A share (0..1) as a whole percentage: "40%", "40%", "٤٠٪".
  w.percent = (share) => numberFormat({ style: "percent" }).format(share);
  // Items as this language lists them: "a, b, and c", "a、b、c", "a وb وc".
  w.list = (items) => new Intl.ListFormat(lang, { type: "conjunction" }).format(items);
  // A time of day in hours and minutes (and seconds), 24-hour: "14:05", never "02:05 م"
  // (CLDR's skeletons Hm and Hms, as Translator.time: "09:05" in English, "9:05" in Japanese).
  w.time = (date, seconds = false) => new Intl.DateTimeFormat(tag, { hour: "numeric",
    minute: "2-digit", ...(seconds ? { second: "2-digit" } : {}), hourCycle: "h23" })
    .format(date);
  const fill = (text, values) => text.replace(/\{(\w+)\}/g, (m, k) => {
    if (!Object.hasOwn(values, k)) return m;
    const v = values[k];
    return typeof v === "number" ? w.num(v) : String(v);
  });
  const lookup = (key) => {
    const m = catalog.messages[key] ?? english.messages[key];
    if (m === undefined) throw new Error(`no message ${key}`);
    return m;
  };
  // The message `key` with its {placeholders} filled (numbers formatted).
  w.t = (key, values = {}) => {
    const m = lookup(key);
    return fill(typeof m === "string" ? m : m.other, values);
  };
  // The message `key` in its plural form for `n` (the placeholder {n}, formatted).
  w.tn = (key, n, values = {}) => {
    const m = lookup(key);
    const forms = typeof m === "string" ? { other: m } : m;
    const own = catalog.messages[key] === m;
    const cat = own ? plurals.select(n) : new Intl.PluralRules(DEFAULT).select(n);
    return fill(forms[cat] ?? forms.other, { n, ...values });
  };
  // Whether the catalogs have a message `key` (this language's or English's).
  w.has = (key) => Object.hasOwn(catalog.messages, key) || Object.hasOwn(english.messages, key);
  // A teaching face's word in this language (its set's [labels] table), else its own label.
  w.label = (set, word) => {
    const ws = catalog.labels[set];
    return (ws && ws[word]) || word;
  };
  // "" when the set has this language's words, else the sentence saying its own names show.
  w.labelNote = (set) => (catalog.labels[set] ? "" : w.t("teach.fallback", { set }));
  return Object.freeze(w);
}

const loaded = new Map([[DEFAULT, Promise.resolve(words(DEFAULT, english))]]);
// The words of `lang` (a catalog's language, see known), its catalog loaded once: for a part
// of a page in a language of its own (the components' lang attribute).
export function wordsFor(lang) {
  if (!loaded.has(lang)) {
    loaded.set(lang, import(`./i18n-${lang}.js`).then((m) => words(lang, m.default)));
  }
  return loaded.get(lang);
}

// The page's own language.
export const PAGE = await wordsFor(LANG);
export const { num, percent, list, time, t, tn, has, label, labelNote } = PAGE;

// A name in running text, direction-isolated (FSI..PDI): it cannot reorder its neighbours.
export const isolate = (name) => `\u2068${name}\u2069`;

// Text of the page's marked elements: data-i18n="key" sets the text, data-i18n-attr=
// "attr:key attr:key" attributes; <html lang> and dir follow the language.
export function localize(root = document) {
  document.documentElement.lang = LANG;
  document.documentElement.dir = DIR;
  for (const el of root.querySelectorAll("[data-i18n]")) el.textContent = t(el.dataset.i18n);
  for (const el of root.querySelectorAll("[data-i18n-attr]")) {
    for (const pair of el.dataset.i18nAttr.split(/\s+/).filter(Boolean)) {
      const [attr, key] = pair.split(":");
      el.setAttribute(attr, t(key));
    }
  }
}

// A <select> of the languages in their own names; a choice is remembered and the page shown
// again in it (a joined map comes back to its seat: the tab keeps its resume secret).
export function languageSwitch(select) {
  select.replaceChildren(...Object.entries(LANGS).map(([code, { name }]) => {
    const o = document.createElement("option");
    o.value = code;
    o.lang = code;
    o.textContent = name;
    o.selected = code === LANG;
    return o;
  }));
  select.setAttribute("aria-label", t("lang.switch"));
  select.addEventListener("change", () => {
    try {
      localStorage.setItem(STORE_KEY, select.value);
    } catch (e) {
      // not remembered: the link's ?lang= is changed instead
    }
    const url = new URL(window.location.href);
    url.searchParams.set("lang", select.value);
    window.location.replace(url.href);
  });
}
