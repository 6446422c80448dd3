// @ts-check
// Tiny DOM helpers: h() builds elements, clear() empties a node, text helpers.

/**
 * What h(), svg() and clear() take as children: nodes, text (numbers and strings) and lists of
 * them; null, undefined and false are skipped (so `cond ? el : null` needs no filtering).
 * @typedef {Node | string | number | boolean | null | undefined | Child[]} Child
 */

/**
 * Attributes of h(): "on…" functions become listeners; `class` adds classes; `dataset` is an
 * object for el.dataset; `value`, `checked`, `selected`, `disabled` set the properties; any
 * other is an attribute (true → present, false/null/undefined → left out).
 * @typedef {Record<string, any>} Attrs
 */

/**
 * The element type of an h() tag: "input" and "input.big#id" give HTMLInputElement, an unknown
 * or computed tag HTMLElement.
 * @template {string} T
 * @typedef {T extends `${infer N}.${string}` ? ElementOf<N>
 *   : T extends `${infer N}#${string}` ? ElementOf<N>
 *   : T extends keyof HTMLElementTagNameMap ? HTMLElementTagNameMap[T]
 *   : HTMLElement} ElementOf
 */

/**
 * h("button.big", {onclick, "aria-label": "…"}, "text", child, …)
 * The tag may carry .classes and #id; attributes starting with "on" become listeners;
 * false/null/undefined attributes and children are skipped. The attributes may be left out
 * (h("p", "text")).
 * @template {string} T
 * @param {T} tag
 * @param {Attrs | Child} [attrs]
 * @param {...Child} children
 * @returns {ElementOf<T>}
 */
export function h(tag, attrs = {}, ...children) {
  const [, name = "div", rest = ""] = tag.match(/^([a-z0-9-]*)(.*)$/i) || [];
  const el = document.createElement(name || "div");
  for (const part of rest.match(/[.#][^.#]+/g) || []) {
    if (part[0] === ".") el.classList.add(part.slice(1));
    else el.id = part.slice(1);
  }
  if (attrs === null || typeof attrs !== "object" || attrs instanceof Node || Array.isArray(attrs)) {
    children.unshift(/** @type {Child} */ (attrs));
    attrs = {};
  }
  /** @type {any} the element's properties set below (value, checked, …) exist on some tags only */
  const props = el;
  for (const [key, value] of Object.entries(/** @type {Attrs} */ (attrs))) {
    if (value === false || value === null || value === undefined) continue;
    if (key.startsWith("on") && typeof value === "function") el.addEventListener(key.slice(2), value);
    else if (key === "class") el.className = [el.className, value].filter(Boolean).join(" ");
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key === "value") props.value = value;
    else if (key === "checked" || key === "selected" || key === "disabled") props[key] = Boolean(value);
    else el.setAttribute(key, value === true ? "" : String(value));
  }
  append(el, children);
  return /** @type {ElementOf<T>} */ (el);
}

/**
 * @param {Element} el
 * @param {Child[]} children
 */
function append(el, children) {
  for (const child of children) {
    if (Array.isArray(child)) append(el, child);
    else if (child !== null && child !== undefined && child !== false) {
      el.append(child instanceof Node ? child : document.createTextNode(String(child)));
    }
  }
}

/**
 * Replace all children of ``el`` with ``children``.
 * @template {Element} E
 * @param {E} el
 * @param {...Child} children
 * @returns {E}
 */
export function clear(el, ...children) {
  el.replaceChildren();
  append(el, children);
  return el;
}

/**
 * An SVG element with attributes (null, undefined and false ones left out).
 * @param {string} tag
 * @param {Record<string, unknown>} [attrs]
 * @param {...Child} children
 * @returns {SVGElement}
 */
export function svg(tag, attrs = {}, ...children) {
  const el = /** @type {SVGElement} */ (document.createElementNS("http://www.w3.org/2000/svg", tag));
  for (const [key, value] of Object.entries(attrs)) {
    if (value !== null && value !== undefined && value !== false) el.setAttribute(key, String(value));
  }
  append(el, children);
  return el;
}

/**
 * The element with this id, which index.html always has; an error if it is missing.
 * @param {string} id
 * @returns {HTMLElement}
 */
export function byId(id) {
  const el = document.getElementById(id);
  if (!el) throw new Error(`index.html has no #${id}`);
  return el;
}

/**
 * A designed empty / loading / error block.
 * @param {"empty" | "loading" | "error"} kind
 * @param {string} title
 * @param {string} [detail]
 * @param {...Child} actions  buttons or links under the text
 */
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

/**
 * A random id usable as an idempotency key (works outside secure contexts too, where the
 * browser has no crypto.randomUUID).
 * @returns {string}
 */
export function uuid() {
  if (typeof globalThis.crypto?.randomUUID === "function") return crypto.randomUUID();
  const b = crypto.getRandomValues(new Uint8Array(16));
  b[6] = (b[6] & 0x0f) | 0x40;
  b[8] = (b[8] & 0x3f) | 0x80;
  const x = [...b].map((v) => v.toString(16).padStart(2, "0")).join("");
  return `${x.slice(0, 8)}-${x.slice(8, 12)}-${x.slice(12, 16)}-${x.slice(16, 20)}-${x.slice(20)}`;
}

/**
 * True when a keyboard event comes from a field that takes text.
 * @param {Event} event
 */
export function typingIn(event) {
  const t = event.target;
  return t instanceof HTMLElement && (t.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(t.tagName));
}

let fieldCounter = 0;

/**
 * A labelled form field: <div class="field"><label for=…>label</label>control help</div>.
 * @param {string} label
 * @param {HTMLElement} control  gets an id if it has none
 * @param {string} [help]  a hint under the control (its aria-describedby)
 */
export function field(label, control, help = "") {
  if (!control.id) control.id = `f${(fieldCounter += 1)}`;
  const helpEl = help ? h("span.small.muted", { id: `${control.id}-help` }, help) : null;
  if (helpEl) control.setAttribute("aria-describedby", helpEl.id);
  return h("div.field", h("label", { for: control.id }, label), control, helpEl);
}
