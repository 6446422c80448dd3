"""``gaitloop simulate study | trials | tune | compare`` and ``gaitloop evaluate``.

Register with :func:`register` (adds the ``simulate`` group and the top-level ``evaluate``).
Heavy imports happen inside the commands so that ``--help`` stays instant.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

simulate_app = typer.Typer(name="simulate", help="Simulated studies and closed-loop trials.",
                           no_args_is_help=True)


def _bar(total: int, desc: str, enabled: bool):  # type: ignore[no-untyped-def]
    from gaitloop.cli.progress import progress_bar

    return progress_bar(total, desc, "subject", enabled)


def _parse_scenarios(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


@simulate_app.command("study")
def simulate_study_cmd(
    out: Path = typer.Option(..., "--out", help="Directory for the tidy tables."),
    subjects: int = typer.Option(16, "--subjects", min=1),
    seed: int = typer.Option(0, "--seed"),
    raters: int = typer.Option(2, "--raters", min=1),
    raw: bool = typer.Option(False, "--raw", help="Also write the raw recordings (CSV)."),
    protocol: str = typer.Option("table8", "--protocol",
                                 help="table8 (paper), space_filling (multi-setting design) or "
                                      "multi_deviation (2–4 settings × 1–3 grid steps off the IPG) or "
                                      "mixed (half Table VIII, half multi_deviation)."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable summary on stdout."),
) -> None:
    """Simulate the paper's data collection (Table VIII) and write it as tidy CSV tables."""
    from gaitloop.formats.simulated_study import study_tables
    from gaitloop.formats.tidy import write_tidy
    from gaitloop.sim.study import simulate_study

    with _bar(subjects, "subjects", not as_json) as bar:
        study = simulate_study(subjects, seed, raters, lambda i, n: bar.update(1), keep_recordings=raw,
                               protocol=protocol)
    write_tidy(out, study_tables(study, raw=raw))
    summary = {"out": str(out), "subjects": subjects, "conditions": len(study.conditions),
               "raters": [r.name for r in study.raters], "seed": seed, "protocol": protocol}
    typer.echo(json.dumps(summary) if as_json else f"wrote {summary['conditions']} conditions to {out}")


def _load_dataset(data: Path):
    from gaitloop.core.dataset import Dataset
    from gaitloop.formats.tidy import read_tidy, tidy_arrays

    tables = read_tidy(data)
    a = tidy_arrays(tables)
    body = {r["subject"]: (float(r["height_m"]), float(r["mass_kg"])) for r in tables.subjects
            if r.get("height_m") not in (None, "") and r.get("mass_kg") not in (None, "")}
    return Dataset(features=a["features"], settings=a["settings"], ratings=a["ratings"],
                   subject=a["subject"], condition=a["condition"], rater=a["rater"],
                   physiological=a["physiological"], anthropometrics=body)


def evaluate_cmd(
    data: Path = typer.Option(..., "--data", help="Tidy study directory."),
    splits: int = typer.Option(500, "--splits", min=1),
    seed: int = typer.Option(0, "--seed"),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes (0: usable CPUs, ≤ 8)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Tables III, IV, V (paper §V) by repeated 80/20 splits, plus Table V of mean reversion.

    After the first splits it prints the whole run's estimate on stderr ("500 splits: about N s
    with W workers"); the progress bar then shows the time left."""
    from gaitloop.cli.progress import progress_bar
    from gaitloop.sim.evaluation import evaluate_study

    dataset = _load_dataset(data)
    if not as_json:
        typer.echo(f"{splits} splits of {len(dataset)} rating samples; the whole run's estimate "
                   "follows after the first splits (--splits 20 for a quick look)", err=True)
    with progress_bar(splits, "splits", "split", not as_json) as bar:
        state = {"done": 0, "told": False}

        def progress(fraction: float, msg: str = "") -> None:
            n = round(fraction * splits)
            bar.update(n - state["done"])
            state["done"] = n
            left, _, estimate = msg.partition(" (")
            if estimate and not state["told"]:  # the first extrapolation: the whole run
                state["told"] = True
                bar.write(estimate.rstrip(")"), file=sys.stderr)
            if n:
                bar.set_postfix_str(left.partition(", ")[2], refresh=False)

        result = evaluate_study(dataset, splits=splits, seed=seed, progress=progress,
                                workers=workers or None)
    if as_json:
        typer.echo(json.dumps(result))
        return
    for line in evaluation_text(result):
        typer.echo(line)


@simulate_app.command("trials")
def simulate_trials_cmd(
    data: Path = typer.Option(..., "--data", help="Tidy study directory to train on."),
    subjects: int = typer.Option(10, "--subjects", min=1),
    seed: int = typer.Option(0, "--seed"),
    scenarios: str = typer.Option("1-10", "--scenarios"),
    cap: int = typer.Option(20, "--cap", min=1),
    recommender: str = typer.Option("forward", "--recommender",
                                    help="Strategy under test: forward (shipped) or paper (the "
                                         "others run as baselines in the same call)."),
    members: int = typer.Option(8, "--members", min=0, help="Ensemble members (forward)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Train on DATA as the training job does (forward: the ForwardConfig defaults), then run
    closed-loop trials (paper §VI) for the chosen strategy and every baseline on the same unseen
    virtual subjects and scenarios."""
    from gaitloop.sim.closed_loop import run_study_trials

    dataset = _load_dataset(data)
    nums = _parse_scenarios(scenarios)
    with _bar(subjects, "subjects", not as_json) as bar:
        result = run_study_trials(dataset, subjects, seed, nums, cap=cap,
                                  progress=lambda i, n: bar.update(1), recommender=recommender,
                                  members=members)
    if as_json:
        typer.echo(json.dumps(result))
        return
    for line in trials_text(result):
        typer.echo(line)


@simulate_app.command("tune")
def simulate_tune_cmd(
    data: Path = typer.Option(..., "--data", help="A simulated study (its subjects are regenerated "
                                                  "from its seed)."),
    grid: str = typer.Option(..., "--grid", help="One ForwardConfig field and its values, e.g. "
                                                 "patience=none,3,4,5,6."),
    folds: int = typer.Option(4, "--folds", min=2, help="Development folds of training subjects."),
    subjects: int = typer.Option(0, "--subjects", min=0,
                                 help="Use the first N training subjects (0: all of them)."),
    seed: int = typer.Option(0, "--seed"),
    cap: int = typer.Option(20, "--cap", min=1),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Compare values of one forward setting on the TRAINING subjects' development folds (each
    fold held out of a refitted model; never the test subjects). Prints reached, APT, improved,
    not degraded (ratings and ground truth) and the A→B→A share per value, to choose or re-check
    the shipped default."""
    from gaitloop.sim.tuning import parse_grid, tune_on_folds

    try:
        name, values = parse_grid(grid)
    except ValueError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    train = _training_subjects(data)
    if train is None:
        typer.echo(f"error: {data} is not a simulated study whose subjects can be regenerated", err=True)
        raise typer.Exit(2)
    train = train[:subjects] if subjects else train
    rows = tune_on_folds(_load_dataset(data), train, name, values, folds=folds, seed=seed, cap=cap)
    if as_json:
        typer.echo(json.dumps({"field": name, "folds": folds, "subjects": [s.code for s in train],
                               "seed": seed, "rows": rows}))
        return

    def fmt(v: float | None) -> str:
        return "—" if v is None else f"{v:.1f}"

    typer.echo(f"{name:>12} {'trials':>6} {'reached%':>8} {'APT':>5} {'adapt':>5} {'impr%':>6} "
               f"{'notdeg%':>7} {'notdegGT%':>9} {'ABA%':>5}")
    for r in rows:
        typer.echo(f"{r['value']!s:>12} {r['trials']:>6} {fmt(r['reached']):>8} {fmt(r['apt']):>5} "
                   f"{fmt(r['adaptations']):>5} {fmt(r['improved']):>6} {fmt(r['not_degraded']):>7} "
                   f"{fmt(r['not_degraded_gt']):>9} {fmt(r['abab']):>5}")


@simulate_app.command("compare")
def simulate_compare_cmd(
    first: Path = typer.Argument(..., help="JSON output of one `simulate trials --json` run."),
    second: Path = typer.Argument(..., help="JSON output of another run on the same trials."),
    strategy: str = typer.Option("forward", "--strategy",
                                 help="Strategy of FIRST to compare (forward, paper, heuristic, ...)."),
    against: str | None = typer.Option(None, "--against",
                                       help="Strategy of SECOND (default: the same as --strategy)."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
) -> None:
    """Paired comparison of two `simulate trials --json` runs on reached (trials reached by only
    one of them, exact two-sided sign test). The runs must use the same --seed, --subjects,
    --scenarios and --cap, so that each trial has the same subject, therapist and walks."""
    from gaitloop.sim.pairing import paired_reached

    def records(path: Path, name: str) -> list:
        try:
            run = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            typer.echo(f"error: cannot read {path}: {exc}", err=True)
            raise typer.Exit(2) from None
        per_trial = run.get("trials") if isinstance(run, dict) else None
        if not isinstance(per_trial, dict):
            typer.echo(f"error: {path} holds no per-trial records (written before they were kept?)",
                       err=True)
            raise typer.Exit(2)
        if name not in per_trial:
            typer.echo(f"error: {path} has no strategy {name!r} (has: {', '.join(per_trial)})", err=True)
            raise typer.Exit(2)
        return per_trial[name]

    a, b = records(first, strategy), records(second, against or strategy)
    try:
        result = paired_reached(a, b)
    except ValueError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    if as_json:
        typer.echo(json.dumps(result))
        return
    typer.echo(", ".join(f"{k}: {v}" for k, v in result.items()))


def _pm(pair: list | None, digits: int = 2) -> str:  # type: ignore[type-arg]
    """``[mean, sd]`` as ``m ± sd`` (– for missing values)."""
    if not pair or pair[0] is None:
        return "–"
    sd = "" if len(pair) < 2 or pair[1] is None else f" ± {pair[1]:.{digits}f}"
    return f"{pair[0]:.{digits}f}{sd}"


def evaluation_text(result: dict) -> list[str]:  # type: ignore[type-arg]
    """Tables III–V of ``evaluate`` as lines (the full numbers are in ``--json``)."""
    meta = result["meta"]
    out = [(f"{meta['splits']} splits, {meta['n_rows']} rating samples of {meta['n_conditions']} "
           f"conditions, seed {meta['seed']} ({meta['seconds']:.0f} s)")]
    for level, phases in result["table3"].items():
        out.append(f"Table III ({level}), mean ± sd over splits of Δr̄ab: the mean predicted "
                   "reward of samples rated a minus that of samples rated b:")
        for phase, d in phases.items():
            out.append(f"  {phase:<4} " + "  ".join(f"{k.replace('d', 'Δr')} {_pm(v)}"
                                                   for k, v in d.items()))
    out.append("Table IV, steady-state model error ē (eq. 9, share of the setting's range):")
    out.append("  " + "  ".join(f"{k} {_pm(v, 3)}" for k, v in result["table4"].items()))
    for level, rows in result["table5"].items():
        out.append(f"Table V ({level}), % of samples: C1 same setting and direction as the "
                   "data collection, C2 same setting, opposite direction, C3 another setting:")
        for setting, c in rows.items():
            out.append(f"  {setting:<15} " + "  ".join(f"{k.upper()} {_pm(v, 1)}"
                                                      for k, v in c.items()))
    return out


def trials_text(result: dict) -> list[str]:  # type: ignore[type-arg]
    """Table VII and the baselines of ``simulate trials`` as lines (all of it in ``--json``)."""
    main = result["recommender"]
    rows = {main: {"reached": result["reached"], "reached_share": result["reached_share"],
                   "not_degraded_gt": result["not_degraded_gt"],
                   "improved_gt": result["improved_gt"]}, **result["baselines"]}

    def pct(v: object) -> str:  # the results are percentages already
        return "–" if not isinstance(v, (int, float)) else f"{v:.1f} %"

    out = [(f"{'strategy':<15} {'reached':>9} {'improved':>9} {'not degraded':>13}   "
           "(ground truth, per trial)")]
    for name, m in rows.items():
        out.append(f"{name:<15} {pct(m.get('reached_share')):>9} {pct(m.get('improved_gt')):>9} "
                   f"{pct(m.get('not_degraded_gt')):>13}")
    t7 = result["table7"]
    apt = "–" if t7.get("apt") is None else f"{t7['apt']:.1f}"
    out.append(f"Table VII of {main}: {t7['trials']} trials, reached {t7['reached']} "
               f"({pct(t7['reached_share'])}), APT {apt}, improved {pct(t7['improved'])}, not "
               f"degraded {pct(t7['not_degraded'])}; answers ✓ {t7['agree']} ✗ {t7['disagree']} "
               f"? {t7['unsure']}, none {t7['no_response']}")
    return out


def _training_subjects(data: Path):
    """The simulated study's own virtual subjects (for tuning), or None when DATA is not a
    simulated study whose subjects can be regenerated from its seed."""
    from gaitloop.formats.tidy import read_tidy
    from gaitloop.sim.tuning import training_subjects

    tables = read_tidy(data)
    seed = tables.metadata.get("seed")
    if seed is None:
        return None
    try:
        return training_subjects(int(seed), tables.subjects)
    except ValueError:
        return None


def register(app: typer.Typer) -> None:
    """Add ``simulate`` (study, trials, tune, compare) and the top-level ``evaluate``."""
    app.add_typer(simulate_app, name="simulate")
    app.command("evaluate")(evaluate_cmd)


__all__ = ["evaluate_cmd", "evaluation_text", "register", "simulate_app", "trials_text"]
