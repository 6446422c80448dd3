// @ts-check
// gaitloop browser UI: boot, sign-in state, role-based navigation and hash routing.

import { api, describe, setUnauthorizedHandler } from "./api.js";
import { byId, clear, h, stateBlock } from "./dom.js";
import { loadMeta, roleLabel } from "./meta.js";
import { connectionBanner, hooks } from "./ui.js";

/** @import { Meta } from "./meta.js" */

/**
 * The signed-in user (GET /auth/me).
 * @typedef {{ id: number, username: string, display_name?: string | null, role: string }} User
 */

/**
 * What a view's mount(root, ctx, params) gets: the signed-in user, GET /meta, navigation.
 * mount returns its unmount function (or null); params are the route's parts after the name.
 * @typedef {object} ViewContext
 * @property {User} me
 * @property {Meta} meta
 * @property {(hash: string) => void} navigate
 */

/**
 * @typedef {object} Route
 * @property {string} title
 * @property {string[]} roles
 * @property {() => Promise<{ mount: (root: HTMLElement, ctx: ViewContext, params: string[]) =>
 *   Promise<(() => void) | null | undefined> }>} load
 */

/**
 * Views by route; each role sees only its own.
 * @type {Record<string, Route>}
 */
export const ROUTES = {
  collect: { title: "Data collection", roles: ["therapist"], load: () => import("./views/therapist.js") },
  trial: { title: "Live trial", roles: ["clinician"], load: () => import("./views/clinician.js") },
  models: { title: "Models", roles: ["researcher"], load: () => import("./views/models.js") },
  evaluation: { title: "Evaluation", roles: ["researcher"], load: () => import("./views/evaluation.js") },
  study: { title: "Study", roles: ["researcher"], load: () => import("./views/study.js") },
  users: { title: "Users", roles: ["admin"], load: () => import("./views/admin.js") },
};

const root = byId("app");
/** @type {{ me: User | null, meta: Meta | null, navigate: (hash: string) => void }} */
const ctx = { me: null, meta: null, navigate };
/** @type {(() => void) | null} */
let unmount = null;
/** @type {string | null} */
let mountedKey = null;

/** @param {string} role */
function routesFor(role) {
  return Object.entries(ROUTES)
    .filter(([, r]) => r.roles.includes(role))
    .map(([k]) => k);
}

/** @param {string} hash */
export function navigate(hash) {
  if (location.hash === hash) route();
  else location.hash = hash;
}

function parseHash() {
  const parts = location.hash.replace(/^#\/?/, "").split("/").filter(Boolean);
  return { name: parts[0] || "", params: parts.slice(1) };
}

function teardown() {
  if (unmount) {
    try {
      unmount();
    } catch (err) {
      console.error(err);
    }
  }
  unmount = null;
  mountedKey = null;
  connectionBanner("view", false);
}

async function route() {
  const { me, meta } = ctx;
  if (!me) return showSignIn();
  if (!meta) return; // boot() routes once /meta is loaded
  const allowed = routesFor(me.role);
  let { name, params } = parseHash();
  if (!name) {
    if (!allowed.length) return showNoViews(me.role);
    history.replaceState(null, "", `#/${allowed[0]}`);
    ({ name, params } = parseHash());
  }
  renderNav(me, name);
  const key = location.hash;
  if (key === mountedKey) return;
  teardown();
  const def = ROUTES[name];
  if (!def || !allowed.includes(name)) {
    clear(
      root,
      stateBlock(
        "error",
        "This view is not available to you",
        def
          ? `${def.title} is for ${def.roles.map((r) => roleLabel(meta, r)).join(", ")}; ` +
              `you are signed in as ${roleLabel(meta, me.role)}.`
          : "There is no such page.",
        allowed.length ? h("a.button", { href: `#/${allowed[0]}` }, `Go to ${ROUTES[allowed[0]].title}`) : null,
      ),
    );
    return;
  }
  mountedKey = key;
  clear(root, stateBlock("loading", `Loading ${def.title}…`));
  document.title = `${def.title} · gaitloop`;
  try {
    const mod = await def.load();
    if (mountedKey !== key) return;
    clear(root);
    unmount = (await mod.mount(root, { me, meta, navigate }, params)) || null;
  } catch (err) {
    console.error(err);
    clear(
      root,
      stateBlock(
        "error",
        `${def.title} could not be shown`,
        describe(err),
        h(
          "button",
          {
            type: "button",
            onclick: () => {
              mountedKey = null;
              route();
            },
          },
          "Try again",
        ),
      ),
    );
  }
}

/**
 * @param {User} me
 * @param {string} active  the route shown
 */
function renderNav(me, active) {
  const nav = byId("nav");
  const links = routesFor(me.role).map((name) =>
    h(
      "a.nav-link",
      {
        href: `#/${name}`,
        "aria-current": name === active ? "page" : null,
      },
      ROUTES[name].title,
    ),
  );
  clear(nav, links);
  clear(
    byId("who"),
    h("span.who-name", { "data-testid": "who-name" }, me.display_name || me.username),
    h("span.role-badge", { "data-testid": "who-role" }, roleLabel(ctx.meta, me.role)),
    h("button.ghost", { type: "button", onclick: signOut }, "Sign out"),
  );
}

/** @param {string} role */
function showNoViews(role) {
  clear(root, stateBlock("empty", "No views for this role", `The role ${role} has no screens in the browser.`));
}

async function signOut() {
  try {
    await api.post("/auth/logout");
  } catch {
    // signed out on the server already, or unreachable: forget the session here either way
  }
  ctx.me = null;
  teardown();
  history.replaceState(null, "", "#/");
  showSignIn();
}

async function showSignIn(message = "") {
  teardown();
  document.title = "Sign in · gaitloop";
  clear(byId("nav"));
  clear(byId("who"));
  const { mount } = await import("./views/signin.js");
  clear(root);
  mount(root, {
    message,
    onSignedIn: (user) => {
      ctx.me = user;
      route();
    },
  });
}

async function checkHealth() {
  const el = byId("service-status");
  try {
    const res = await fetch("/api/v1/health", { headers: { Accept: "application/json" } });
    const body = await res.json();
    const ok = res.ok && body.status === "ok";
    el.textContent = ok ? `service ok · v${body.version}` : "service degraded: database unreachable";
    el.className = "status " + (ok ? "ok" : "bad");
  } catch {
    el.textContent = "service unreachable";
    el.className = "status bad";
  }
}

async function boot() {
  checkHealth();
  setUnauthorizedHandler(() => {
    if (ctx.me) {
      ctx.me = null;
      showSignIn("Your session has ended. Please sign in again.");
    }
  });
  try {
    ctx.meta = await loadMeta();
  } catch (err) {
    clear(
      root,
      stateBlock(
        "error",
        "The server's reference data could not be loaded",
        describe(err),
        h("button", { type: "button", onclick: () => location.reload() }, "Reload"),
      ),
    );
    return;
  }
  try {
    ctx.me = await api.get("/auth/me");
  } catch {
    ctx.me = null;
  }
  window.addEventListener("hashchange", route);
  route();
}

hooks.ctx = ctx;
boot();
