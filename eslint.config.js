// ESLint for the browser UI (frontend/js: plain ES modules, no build step) and this file.
// `npm run lint`; `npm run check` runs it with the type check and the format check.

import js from "@eslint/js";
import globals from "globals";

export default [
  // only the UI is JavaScript of this project (`npm run lint` names frontend/ and this file)
  { ignores: ["**/node_modules/", ".venv/", ".tools/", "var/", "backend/", "bench/", "docs/", "tests/"] },
  js.configs.recommended,
  {
    files: ["frontend/js/**/*.js"],
    languageOptions: { ecmaVersion: 2022, sourceType: "module", globals: globals.browser },
    linterOptions: { reportUnusedDisableDirectives: "error" },
    rules: {
      // prettier breaks code at 120 columns but not strings or comments: they are kept short here
      "max-len": ["error", { code: 120, ignoreUrls: true }],
      "no-unused-vars": ["error", { args: "after-used", caughtErrors: "none" }],
      eqeqeq: ["error", "always"],
      "prefer-const": "error",
      "no-var": "error",
    },
  },
  {
    files: ["eslint.config.js"],
    languageOptions: { sourceType: "module", globals: globals.node },
  },
];
