// @ts-check
// App-wide feedback: toasts, the connection banner, and a busy wrapper for buttons.

import { describe } from "./api.js";
import { byId, h } from "./dom.js";

/**
 * Handles for the browser console and the browser tests, as window.gaitloop: the app's state
 * (ctx) and the live trial's stream (trialStream).
 * @type {Record<string, any>}
 */
export const hooks = {};
Object.assign(window, { gaitloop: hooks });

// The toasts stay in a narrow column at the bottom left, in the space the views keep free of
// controls (app.css, "toasts"); at most two at a time, so the column stays that short.
const MAX_TOASTS = 2;

/**
 * A passing notification.
 * @param {string} message
 * @param {"info" | "ok" | "error"} [kind]
 * @param {number} [ms]  how long it stays
 */
export function toast(message, kind = "info", ms = 2500) {
  const box = byId("toasts");
  const el = document.createElement("div");
  el.className = `toast toast-${kind}`;
  el.textContent = message;
  box.append(el);
  while (box.children.length > MAX_TOASTS) box.firstElementChild?.remove();
  setTimeout(() => el.remove(), ms);
}

/**
 * An error as a toast that stays longer: "prefix: what went wrong".
 * @param {unknown} err
 * @param {string} [prefix]
 */
export function toastError(err, prefix = "") {
  toast((prefix ? prefix + ": " : "") + describe(err), "error", 7000);
}

/** @type {Map<string, string>} */
const owners = new Map();

/**
 * Show or hide the connection banner; several owners (streams) may report at once.
 * @param {string} owner
 * @param {boolean} lost
 * @param {string} [message]  what the banner says while this owner's connection is lost
 */
export function connectionBanner(owner, lost, message = "") {
  if (lost) owners.set(owner, message);
  else owners.delete(owner);
  const el = byId("conn-banner");
  const first = [...owners.values()][0];
  el.hidden = !first;
  el.textContent = first || "";
}

/**
 * Disable a button while ``fn`` runs; report its error as a toast.
 * @template T
 * @param {HTMLButtonElement} button
 * @param {() => Promise<T>} fn
 * @param {string} [errorPrefix]
 * @returns {Promise<T | undefined>} what fn resolved with; undefined when it failed
 */
export async function busy(button, fn, errorPrefix = "") {
  const was = button.disabled;
  button.disabled = true;
  button.setAttribute("aria-busy", "true");
  try {
    return await fn();
  } catch (err) {
    toastError(err, errorPrefix);
    return undefined;
  } finally {
    button.disabled = was;
    button.removeAttribute("aria-busy");
  }
}

/**
 * An inline question next to a control, for actions that change what others get: the action
 * runs only on the confirming button; Cancel (or a second question) takes it back.
 * @param {HTMLElement} container  where the question appears (appended)
 * @param {string} question
 * @param {string} yes  the confirming button's words
 * @param {() => void} onYes
 * @param {() => void} [onNo]
 */
export function confirmInline(container, question, yes, onYes, onNo = () => {}) {
  container.querySelector(".confirm-inline")?.remove();
  const box = h(
    "div.confirm-inline",
    { role: "group", "aria-label": question },
    h("p.small", question),
    h(
      "div.row",
      h(
        "button.primary",
        {
          type: "button",
          onclick: () => {
            box.remove();
            onYes();
          },
        },
        yes,
      ),
      h(
        "button",
        {
          type: "button",
          onclick: () => {
            box.remove();
            onNo();
          },
        },
        "Cancel",
      ),
    ),
  );
  container.append(box);
  box.querySelector("button")?.focus();
  return box;
}
