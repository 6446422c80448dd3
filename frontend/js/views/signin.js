// @ts-check
// Sign-in: username and password; the server sets the session and CSRF cookies.

import { ApiError, api, describe } from "../api.js";
import { h } from "../dom.js";

/**
 * @param {HTMLElement} root
 * @param {{ message?: string, onSignedIn: (user: import("../app.js").User) => void }} options
 */
export function mount(root, { message, onSignedIn }) {
  const error = h("p.form-error", { id: "signin-error", role: "alert" }, message || "");
  const user = h("input", {
    id: "username",
    name: "username",
    autocomplete: "username",
    required: true,
    autocapitalize: "none",
  });
  const pass = h("input", {
    id: "password",
    name: "password",
    type: "password",
    autocomplete: "current-password",
    required: true,
  });
  const submit = h("button.primary.big", { type: "submit" }, "Sign in");
  const form = h(
    "form.card.signin",
    {
      "aria-labelledby": "signin-title",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        submit.disabled = true;
        try {
          const out = await api.post("/auth/login", { username: user.value.trim(), password: pass.value });
          onSignedIn(out.user);
        } catch (err) {
          error.textContent =
            err instanceof ApiError && err.status === 401 ? "Wrong username or password." : describe(err);
          pass.select();
        } finally {
          submit.disabled = false;
        }
      },
    },
    h("h2", { id: "signin-title" }, "Sign in"),
    h("p.muted", "Therapists collect ratings, clinicians run live trials, researchers train models."),
    h("label", { for: "username" }, "Username"),
    user,
    h("label", { for: "password" }, "Password"),
    pass,
    error,
    submit,
  );
  root.append(form);
  user.focus();
}
