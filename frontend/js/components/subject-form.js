// @ts-check
// Register a subject: a pseudonymous code and body data (never a name), optionally the IPG.

import { api, describe } from "../api.js";
import { field, h } from "../dom.js";
import { inputBounds } from "../meta.js";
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
  // the server's limits of a new subject's fields (GET /meta subject_fields)
  const limits = meta.subject_fields;
  const code = h("input", {
    name: "code",
    required: true,
    maxlength: limits.code_max_length,
    placeholder: "e.g. S-07",
    pattern: meta.subject_code.pattern,
    title: meta.subject_code.rule,
    "aria-describedby": "code-help",
  });
  /**
   * @param {string} name
   * @param {number} step
   */
  const number = (name, step) =>
    h("input", { name, type: "number", ...inputBounds(limits[name], step), step: String(step), required: true });
  const height = number("height_cm", 0.1);
  const weight = number("weight_kg", 0.1);
  const age = number("age_years", 1);
  const sex = h(
    "select",
    { name: "sex" },
    limits.sex.map((s) => h("option", { value: s, selected: s === limits.sex_default }, s)),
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
