// Tiny DOM helpers: h() builds elements, clear() empties a node, text helpers.

/**
 * h("button.big", {onclick, "aria-label": "…"}, "text", child, …)
 * The tag may carry .classes and #id; attributes starting with "on" become listeners;
 * false/null/undefined attributes and children are skipped.
 */
export function h(tag, attrs = {}, ...children) {
  const [, name = "div", rest = ""] = tag.match(/^([a-z0-9-]*)(.*)$/i);
  const el = document.createElement(name || "div");
  for (const part of rest.match(/[.#][^.#]+/g) || []) {
    if (part[0] === ".") el.classList.add(part.slice(1));
    else el.id = part.slice(1);
  }
  if (attrs === null || typeof attrs !== "object" || attrs instanceof Node || Array.isArray(attrs)) {
    children.unshift(attrs);
    attrs = {};
  }
  for (const [key, value] of Object.entries(attrs)) {
    if (value === false || value === null || value === undefined) continue;
    if (key.startsWith("on") && typeof value === "function") el.addEventListener(key.slice(2), value);
    else if (key === "class") el.className = [el.className, value].filter(Boolean).join(" ");
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key === "value") el.value = value;
    else if (key === "checked" || key === "selected" || key === "disabled") el[key] = Boolean(value);
    else el.setAttribute(key, value === true ? "" : String(value));
  }
  append(el, children);
  return el;
}

function append(el, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
}

/** Replace all children of ``el`` with ``children``. */
export function clear(el, ...children) {
  el.replaceChildren();
  append(el, children);
  return el;
}

/** An SVG element with attributes. */
export function svg(tag, attrs = {}, ...children) {
  const el = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value !== null && value !== undefined && value !== false) el.setAttribute(key, String(value));
  }
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** A designed empty / loading / error block. kind: "empty" | "loading" | "error". */
export function stateBlock(kind, title, detail = "", ...actions) {
  const icon = { empty: "○", loading: "…", error: "!" }[kind] || "";
  return h(
    `div.state.state-${kind}`,
    { role: kind === "error" ? "alert" : "status" },
    h("span.state-icon", { "aria-hidden": "true" }, icon),
    h(
      "div.state-text",
      h("strong", title),
      detail ? h("p", detail) : null,
      actions.length ? h("div.state-actions", actions) : null,
    ),
  );
}

/** A random id usable as an idempotency key (works outside secure contexts too). */
export function uuid() {
  if (globalThis.crypto?.randomUUID) return crypto.randomUUID();
  const b = crypto.getRandomValues(new Uint8Array(16));
  b[6] = (b[6] & 0x0f) | 0x40;
  b[8] = (b[8] & 0x3f) | 0x80;
  const x = [...b].map((v) => v.toString(16).padStart(2, "0")).join("");
  return `${x.slice(0, 8)}-${x.slice(8, 12)}-${x.slice(12, 16)}-${x.slice(16, 20)}-${x.slice(20)}`;
}

/** True when a keyboard event comes from a field that takes text. */
export function typingIn(event) {
  const t = event.target;
  return t instanceof HTMLElement && (t.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(t.tagName));
}

let fieldCounter = 0;

/** A labelled form field: <div class="field"><label for=…>label</label>control help</div>. */
export function field(label, control, help = "") {
  if (!control.id) control.id = `f${(fieldCounter += 1)}`;
  const helpEl = help ? h("span.small.muted", { id: `${control.id}-help` }, help) : null;
  if (helpEl) control.setAttribute("aria-describedby", helpEl.id);
  return h("div.field", h("label", { for: control.id }, label), control, helpEl);
}
