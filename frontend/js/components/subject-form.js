// @ts-check
// Register a subject: a pseudonymous code and body data (never a name), optionally the IPG.

import { api, describe } from "../api.js";
import { field, h } from "../dom.js";
import { settingsEditor } from "./settings-editor.js";

/** @import { Meta } from "../meta.js" */

/**
 * @param {Meta} meta
 * @param {object} handlers
 * @param {(subject: any) => void} handlers.onCreated  with the new subject (POST /subjects' answer)
 * @param {() => void} [handlers.onCancel]  shows a Cancel button
 */
export function subjectForm(meta, { onCreated, onCancel }) {
  const error = h("p.form-error", { role: "alert" });
  const code = h("input", {
    name: "code",
    required: true,
    maxlength: 32,
    placeholder: "e.g. S-07",
    pattern: meta.subject_code.pattern,
    title: meta.subject_code.rule,
    "aria-describedby": "code-help",
  });
  const height = h("input", { name: "height_cm", type: "number", min: 101, max: 230, step: "0.1", required: true });
  const weight = h("input", { name: "weight_kg", type: "number", min: 21, max: 200, step: "0.1", required: true });
  const age = h("input", { name: "age_years", type: "number", min: 1, max: 120, step: 1, required: true });
  const sex = h(
    "select",
    { name: "sex" },
    ["unknown", "female", "male", "other"].map((s) => h("option", { value: s }, s)),
  );
  const withIpg = h("input", { type: "checkbox", id: "with-ipg" });
  const ipg = settingsEditor(meta, {}, { idPrefix: "new-ipg" });
  const ipgBox = h("div", { hidden: true }, ipg.el);
  withIpg.addEventListener("change", () => {
    ipgBox.hidden = !withIpg.checked;
  });
  const submit = h("button.primary.big", { type: "submit" }, "Register subject");
  const form = h(
    "form.card.stack",
    {
      "aria-label": "New subject",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        submit.disabled = true;
        try {
          /** @type {Record<string, unknown>} */
          const body = {
            code: code.value.trim(),
            height_cm: Number(height.value),
            weight_kg: Number(weight.value),
            age_years: Number(age.value),
            sex: sex.value,
          };
          if (withIpg.checked) body.physiological_settings = ipg.values();
          onCreated(await api.post("/subjects", body));
        } catch (err) {
          error.textContent = describe(err);
        } finally {
          submit.disabled = false;
        }
      },
    },
    h("h3", "New subject"),
    h(
      "p.small.muted",
      { id: "code-help" },
      "Use a pseudonymous code only — never a name, initials or a date of birth.",
    ),
    h(
      "div.form-grid",
      field("Code", code),
      field("Height (cm)", height),
      field("Weight (kg)", weight),
      field("Age (years)", age),
      field("Sex", sex),
    ),
    h("label.row", withIpg, "Record the initial physiological gait (IPG) settings now"),
    ipgBox,
    error,
    h("div.row", submit, onCancel ? h("button", { type: "button", onclick: onCancel }, "Cancel") : null),
  );
  return form;
}
