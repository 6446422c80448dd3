// gaitloop browser UI: boot, sign-in state, role-based navigation and hash routing.

import { api, describe, setUnauthorizedHandler } from "./api.js";
import { clear, h, stateBlock } from "./dom.js";
import { loadMeta } from "./meta.js";
import { connectionBanner } from "./ui.js";

/** Views by route; each role sees only its own. */
export const ROUTES = {
  collect: { title: "Data collection", roles: ["therapist"], load: () => import("./views/therapist.js") },
  trial: { title: "Live trial", roles: ["clinician"], load: () => import("./views/clinician.js") },
  models: { title: "Models", roles: ["researcher"], load: () => import("./views/models.js") },
  evaluation: { title: "Evaluation", roles: ["researcher"], load: () => import("./views/evaluation.js") },
  study: { title: "Study", roles: ["researcher"], load: () => import("./views/study.js") },
  users: { title: "Users", roles: ["admin"], load: () => import("./views/admin.js") },
};

const ROLE_NAMES = { therapist: "Therapist", clinician: "Clinician", researcher: "Researcher", admin: "Administrator" };

const root = document.getElementById("app");
const ctx = { me: null, meta: null, navigate };
let unmount = null;
let mountedKey = null;

function routesFor(role) {
  return Object.entries(ROUTES)
    .filter(([, r]) => r.roles.includes(role))
    .map(([k]) => k);
}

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
  if (!ctx.me) return showSignIn();
  const allowed = routesFor(ctx.me.role);
  let { name, params } = parseHash();
  if (!name) {
    if (!allowed.length) return showNoViews();
    history.replaceState(null, "", `#/${allowed[0]}`);
    ({ name, params } = parseHash());
  }
  renderNav(name);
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
          ? `${def.title} is for ${def.roles.map((r) => ROLE_NAMES[r]).join(", ")}; you are signed in as ${ROLE_NAMES[ctx.me.role] || ctx.me.role}.`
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
    unmount = (await mod.mount(root, ctx, params)) || null;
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

function renderNav(active) {
  const nav = document.getElementById("nav");
  const links = routesFor(ctx.me.role).map((name) =>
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
  const who = document.getElementById("who");
  clear(
    who,
    h("span.who-name", { "data-testid": "who-name" }, ctx.me.display_name || ctx.me.username),
    h("span.role-badge", { "data-testid": "who-role" }, ROLE_NAMES[ctx.me.role] || ctx.me.role),
    h("button.ghost", { type: "button", onclick: signOut }, "Sign out"),
  );
}

function showNoViews() {
  clear(root, stateBlock("empty", "No views for this role", `The role ${ctx.me.role} has no screens in the browser.`));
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
  clear(document.getElementById("nav"));
  clear(document.getElementById("who"));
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
  const el = document.getElementById("service-status");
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

window.gaitloop = { ctx };
boot();
