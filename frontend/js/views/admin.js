// @ts-check
// Admin — users and roles (GET/POST/PATCH /api/v1/users).

import { api, describe } from "../api.js";
import { clear, field, h, stateBlock } from "../dom.js";
import { fmtTime } from "../meta.js";
import { busy, confirmInline, toast } from "../ui.js";

/** @import { ViewContext } from "../app.js" */

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 */
export async function mount(root, ctx) {
  const roles = ctx.meta.roles; // the server's roles, in its order
  const listBox = h("div", stateBlock("loading", "Loading users…"));
  const error = h("p.form-error", { role: "alert" });
  const username = h("input", {
    id: "new-username",
    name: "username",
    required: true,
    minlength: 2,
    maxlength: 64,
    autocomplete: "off",
  });
  const display = h("input", { id: "new-display", name: "display_name", maxlength: 128 });
  const role = h(
    "select",
    { id: "new-role", name: "role" },
    roles.map((r) => h("option", { value: r.name }, r.label)),
  );
  const password = h("input", {
    id: "new-password",
    name: "password",
    type: "password",
    required: true,
    autocomplete: "new-password",
  });
  const create = h("button.primary.big", { type: "submit" }, "Create user");
  const form = h(
    "form.stack",
    {
      "aria-label": "New user",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        await busy(create, async () => {
          try {
            const u = await api.post("/users", {
              username: username.value.trim(),
              display_name: display.value.trim(),
              role: role.value,
              password: password.value,
            });
            toast(`User ${u.username} created`, "ok");
            form.reset();
            load();
          } catch (err) {
            error.textContent = describe(err);
          }
        });
      },
    },
    h(
      "div.form-grid",
      field("Username", username),
      field("Display name", display),
      field("Role", role),
      field("Initial password", password),
    ),
    error,
    h("div.row", create),
  );

  root.append(
    h(
      "div.stack",
      h(
        "section.card",
        { "aria-labelledby": "users-title" },
        h("h2", { id: "users-title" }, "Users and roles"),
        listBox,
      ),
      h("section.card", { "aria-labelledby": "new-user-title" }, h("h2", { id: "new-user-title" }, "New user"), form),
    ),
  );

  async function patch(user, body, control) {
    await busy(control, async () => {
      try {
        await api.patch(`/users/${user.id}`, body);
        toast(`${user.username} updated`, "ok");
      } catch (err) {
        toast(describe(err), "error");
      }
      load();
    });
  }

  async function load() {
    let users;
    try {
      users = await api.get("/users");
    } catch (err) {
      clear(
        listBox,
        stateBlock(
          "error",
          "Users could not be loaded",
          describe(err),
          h("button", { type: "button", onclick: load }, "Try again"),
        ),
      );
      return;
    }
    if (!users.length) return clear(listBox, stateBlock("empty", "No users", "Create the first user below."));
    clear(
      listBox,
      h(
        "table",
        { "data-testid": "users-table" },
        h(
          "thead",
          h(
            "tr",
            ["User", "Display name", "Role", "Active", "Created", "Password"].map((t) => h("th", { scope: "col" }, t)),
          ),
        ),
        h(
          "tbody",
          users.map((u) => {
            const self = u.id === ctx.me.id;
            // a role decides what the person may see and change: the change waits for a confirmation
            const sel = h(
              "select",
              {
                "aria-label": `Role of ${u.username}`,
                disabled: self,
                onchange: (e) =>
                  confirmInline(
                    e.target.closest("td"),
                    `Change ${u.username} from ${u.role} to ${e.target.value}? ` +
                      `They get what a ${e.target.value} may see and do.`,
                    "Change role",
                    () => patch(u, { role: e.target.value }, e.target),
                    () => {
                      e.target.value = u.role;
                    },
                  ),
              },
              roles.map((r) => h("option", { value: r.name, selected: r.name === u.role }, r.label)),
            );
            // a switch: on = the account may sign in; the symbol repeats the word, for sighted users only
            const toggle = h(
              "button",
              {
                type: "button",
                role: "switch",
                "aria-checked": String(u.active),
                "aria-label": `${u.username} ${u.active ? "active" : "inactive"}`,
                disabled: self,
                onclick: (e) => patch(u, { active: !u.active }, e.currentTarget),
              },
              h("span", { "aria-hidden": "true" }, u.active ? "✓" : "✗"),
              u.active ? "active" : "inactive",
            );
            const reset = h(
              "button",
              { type: "button", onclick: (e) => passwordPanel(u, e.currentTarget.closest("td")) },
              "Reset password…",
            );
            return h(
              "tr",
              { dataset: { username: u.username } },
              h("th", { scope: "row" }, u.username, self ? h("span.small.muted", " (you)") : null),
              h("td", u.display_name),
              h("td", sel),
              h("td", toggle),
              h("td.small", fmtTime(u.created_at)),
              h("td", reset),
            );
          }),
        ),
      ),
    );
  }
  // The way back into an account: a new password, checked by the server's rules; the user is
  // signed out everywhere (PATCH /users/{id} {password}).
  function passwordPanel(u, cell) {
    cell.querySelector(".password-reset")?.remove();
    const input = h("input", {
      type: "password",
      autocomplete: "new-password",
      required: true,
      minlength: 10,
      "aria-label": `New password for ${u.username}`,
    });
    const err = h("p.form-error", { role: "alert" });
    const save = h("button.primary", { type: "submit" }, "Set password");
    const panel = h(
      "form.password-reset.stack",
      {
        "aria-label": `Reset the password of ${u.username}`,
        onsubmit: async (e) => {
          e.preventDefault();
          err.textContent = "";
          await busy(save, async () => {
            try {
              await api.patch(`/users/${u.id}`, { password: input.value });
              panel.remove();
              toast(`Password of ${u.username} reset; they are signed out everywhere`, "ok");
            } catch (ex) {
              err.textContent = describe(ex);
            }
          });
        },
      },
      h(
        "p.small",
        `${u.username} will be signed out on every device and must use the new password. Hand it over in person.`,
      ),
      input,
      err,
      h("div.row", save, h("button", { type: "button", onclick: () => panel.remove() }, "Cancel")),
    );
    cell.append(panel);
    input.focus();
  }

  await load();
  return null;
}
