"""Build study manifests (and their recording files) for the study-import tests."""

from __future__ import annotations

import csv
import io
import math
import zipfile
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"
SETTINGS = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 59.0, "knee_offset": 2.0,
            "speed": 2.0, "orthosis_speed": 0.6}
PHASES = ("HS", "MS", "TO", "MSW")


def degrees_recording(keep_rows: int) -> str:
    """The example recording as another system writes it: other channel names, angles in
    degrees, time in ms; its first ``keep_rows`` samples."""
    lines = EXAMPLE.read_text().splitlines()
    names = lines[0].split(",")
    out = ["Time [ms]," + ",".join(
        f"{n} [deg]" if "angle" in n else n for n in names[1:])]
    for line in lines[2:2 + keep_rows]:
        cells = [float(c) for c in line.split(",")]
        cells = [cells[0] * 1000.0] + [v * 180.0 / math.pi if "angle" in n else v
                                       for n, v in zip(names[1:], cells[1:], strict=True)]
        out.append(",".join(f"{v:.10g}" for v in cells))
    return "\n".join(out) + "\n"


def si_recording(keep_rows: int) -> str:
    lines = EXAMPLE.read_text().splitlines()
    return "\n".join(lines[: 2 + keep_rows]) + "\n"


def write_study(folder: Path, rows: list[dict[str, object]], files: dict[str, str]) -> Path:
    """manifest.csv with ``rows`` (columns in first-seen order) plus the recording files."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    path = folder / "manifest.csv"
    path.write_text(buf.getvalue())
    return path


def zip_folder(folder: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())
    return buf.getvalue()


def ratings(rater: str, values: tuple[int, int, int, int]) -> dict[str, object]:
    return {f"rating.{rater}.{p}": v for p, v in zip(PHASES, values, strict=True)}


def two_subject_study(folder: Path) -> Path:
    """Two subjects, three sessions, five conditions: BWS 27.3 / 21 / 27 kg (0.1- and 1-kg
    values), one recording in degrees under other names, two raters (T2 skips one condition)."""
    body = {"height_cm": 171, "weight_kg": 68.5, "age_years": 44, "sex": "female"}
    ipg = {f"ipg.{k}": v for k, v in {**SETTINGS, "bws": 27.3}.items()}
    rows: list[dict[str, object]] = [
        {"subject": "EXT-01", "session": "visit-1", "condition": 1, **SETTINGS, "bws": 27.3,
         "recording": "rec/ext01_1.csv", "transient_s": 2, **body, **ipg,
         **ratings("T1", (3, 3, 2, 3)), **ratings("T2", (3, 2, 2, 3))},
        {"subject": "EXT-01", "session": "visit-1", "condition": 2, **SETTINGS, "bws": 21,
         "recording": "rec/ext01_2.csv", "transient_s": 0,
         **ratings("T1", (2, 2, 1, 2)), **ratings("T2", ("", "", "", ""))},
        {"subject": "EXT-01", "session": "visit-2", "condition": 1, **SETTINGS, "bws": 27,
         "recording": "rec/ext01_3.csv", "transient_s": 2,
         **ratings("T1", (1, 2, 2, 2)), **ratings("T2", (1, 1, 2, 2))},
        {"subject": "EXT-02", "session": "visit-1", "condition": 1, **SETTINGS,
         "hip_rom": 44, "bws": 30.5, "recording": "rec/ext02_1.csv", "transient_s": 2,
         "height_cm": 182, "weight_kg": 80, "age_years": 51, "sex": "male",
         **ratings("T1", (2, 3, 3, 3)), **ratings("T2", (3, 3, 3, 3))},
        {"subject": "EXT-02", "session": "visit-1", "condition": 2, **SETTINGS,
         "knee_rom": 62, "bws": 30.5, "recording": "rec/ext02_2.csv", "transient_s": 2,
         **ratings("T1", (3, 3, 3, 3)), **ratings("T2", (3, 3, 2, 3))},
    ]
    files = {"rec/ext01_1.csv": si_recording(2000), "rec/ext01_2.csv": degrees_recording(1900),
             "rec/ext01_3.csv": si_recording(1800), "rec/ext02_1.csv": si_recording(1700),
             "rec/ext02_2.csv": degrees_recording(1600)}
    return write_study(folder, rows, files)
