"""Cost of one `forward` recommendation, with its ensemble (as shipped) and with the main model only.

A live trial waits for this call after every measurement (60 s of walking), so it is reported per
recommendation; the ratio compares the two on the same contexts, interleaved.

Run:  .venv/bin/python bench/bench_forward.py                (≈ 2 min: trains on a 16-subject study)
      .venv/bin/python bench/bench_forward.py --data /tmp/gl_md40   (a study on disk instead)

What is timed: ``ForwardRecommender.recommend`` with the ensemble (``--members``, default 8) and
without it (``ensemble=False``: no confidence) on every context of a few seeded closed-loop trials (therapist ratings and the trial's history
included, as in the product), each configuration ``--repeat`` times per context.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np


class _Recorder:
    """Passes every context on to ``inner`` and keeps it."""

    name = "forward"

    def __init__(self, inner: object) -> None:
        self.inner, self.contexts = inner, []

    def recommend(self, ctx):  # type: ignore[no-untyped-def]
        self.contexts.append(ctx)
        return self.inner.recommend(ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, help="tidy study directory (default: simulate 16 subjects)")
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--trials", type=int, default=4, help="seeded trials whose contexts are timed")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from gaitloop.core.forward import ForwardRecommender, train_forward
    from gaitloop.core.model import Hyperparameters, train_model
    from gaitloop.sim.protocols import SCENARIOS
    from gaitloop.sim.subjects import sample_subjects
    from gaitloop.sim.therapist import sample_raters
    from gaitloop.sim.trials import seeded_trial

    t0 = time.perf_counter()
    if args.data is not None:
        from gaitloop.cli.sim import _load_dataset

        dataset = _load_dataset(args.data)
    else:
        from gaitloop.sim.study import simulate_study

        dataset = simulate_study(16, seed=1, protocol="multi_deviation").to_dataset()
    model = train_forward(dataset, train_model(dataset, Hyperparameters()), members=args.members, seed=1)
    train_s = time.perf_counter() - t0
    on = ForwardRecommender(model)
    off = ForwardRecommender(model, ensemble=False)

    subjects = sample_subjects(args.trials, np.random.default_rng(5), prefix="B")
    profiles = sample_raters(2, np.random.default_rng(6))
    contexts = []
    for j, s in enumerate(subjects):
        rec = _Recorder(on)
        seeded_trial(s, j, SCENARIOS[j % len(SCENARIOS)], lambda _s, _k, rec=rec: rec, profiles, 9, cap=12)
        contexts += rec.contexts

    times: dict[str, list[float]] = {"ensemble": [], "main only": []}
    for _ in range(args.repeat):
        for ctx in contexts:
            for name, strategy in (("ensemble", on), ("main only", off)):
                t = time.perf_counter()
                strategy.recommend(ctx)
                times[name].append(time.perf_counter() - t)

    print(f"# forward recommendation, {args.members} members, {len(contexts)} contexts × {args.repeat}; "
          f"python {platform.python_version()}, {os.cpu_count()} cpus; training {train_s:.0f} s")
    med = {}
    for name, ts in times.items():
        ms = np.asarray(ts) * 1000
        med[name] = statistics.median(ms)
        print(f"{name:14s} median {med[name]:7.2f} ms   p90 {np.percentile(ms, 90):7.2f} ms   "
              f"max {ms.max():7.2f} ms")
    print(f"ratio ensemble/main only (medians): {med['posterior on'] / med['posterior off']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
