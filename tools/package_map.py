"""Print the package map of docs/architecture.md: modules and lines per package of gaitloop.

Run from the repository root: ``.venv/bin/python tools/package_map.py``.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "backend" / "gaitloop"
ORDER = ["cli", "api", "demo", "viz", "accounts", "study", "trials", "learning", "exports",
         "web", "runtime", "formats", "db", "sim", "core"]


def main() -> None:
    print("| package | modules | lines |")
    print("|---|---:|---:|")
    total_m = total_l = 0
    for name in ORDER:
        files = sorted((ROOT / name).rglob("*.py"))
        lines = sum(len(f.read_text(encoding="utf-8").splitlines()) for f in files)
        total_m += len(files)
        total_l += lines
        print(f"| `{name}` | {len(files)} | {lines} |")
    top = sorted(ROOT.glob("*.py"))
    top_lines = sum(len(f.read_text(encoding="utf-8").splitlines()) for f in top)
    print(f"| top level ({', '.join(f.stem for f in top)}) | {len(top)} | {top_lines} |")
    print(f"| all | {total_m + len(top)} | {total_l + top_lines} |")


if __name__ == "__main__":
    main()
