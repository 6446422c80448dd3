"""A self-contained viewer demo without a database: ``python -m gaitloop.viz.demo``.

One virtual trial: a simulated subject walks the virtual Lokomat (streamed as ``measurement``
events on the in-process bus, like the trial engine does), a model trained on the small
synthetic study of :mod:`gaitloop.core.synthetic` supplies the reward landscape, and its
recommendation for one synthetic measurement gives the ghost. Used by the viewer tests, for the
screenshots in docs/images/, and for working on the viewer without running the app.
"""

from __future__ import annotations

import argparse
import threading
import time
from functools import lru_cache
from typing import Any

import numpy as np

from gaitloop.core.model import train_model
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.core.signals import plot_payload
from gaitloop.core.synthetic import synthetic_study
from gaitloop.runtime import events
from gaitloop.runtime.virtual_device import virtual_body
from gaitloop.sim.plant import VirtualLokomat
from gaitloop.viz.feed import TrialSummary, TrialView
from gaitloop.viz.viewer import TrialViewer, viewer_url

__all__ = ["DemoFeed", "Walker", "demo_model", "main", "measurement_payload"]

DEMO_SETTINGS = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 50.0, "knee_offset": 2.0,
                 "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}


@lru_cache(maxsize=2)
def demo_model(seed: int = 1) -> tuple[Any, np.ndarray]:
    """(TrainedModel, raw features (4, 12) of one deviated synthetic condition)."""

    ds = synthetic_study(n_subjects=4, seed=seed)
    model = train_model(ds)
    worst = int(np.argmin(ds.ratings.sum(axis=1)))
    return model, np.asarray(ds.features[worst], dtype=float)


class DemoFeed:
    """A :class:`~gaitloop.viz.feed.ViewerFeed` holding in-memory trials.

    ``device="virtual"`` makes the ghost come from the simulator; ``"external"`` from the
    steady-state model.
    """

    def __init__(self, trial_id: int = 1, device: str = "virtual", height_m: float = 1.75,
                 code: str = "S-DEMO", with_recommendation: bool = True) -> None:

        self.model, self.features = demo_model()
        self.body = virtual_body(code, height_m * 100.0, 72.0, 45, "female")
        rec = None
        if with_recommendation:
            rec = self.model.recommend(self.features, as_array(DEMO_SETTINGS)).to_dict()
            rec["model_version"] = 1
        self.views = {trial_id: TrialView(
            trial_id=trial_id, subject_code=code, height_m=height_m, device=device,
            state="running", step_index=0, settings=dict(DEMO_SETTINGS), model=self.model,
            model_version=1, features=self.features, recommendation=rec,
            body=self.body if device == "virtual" else None)}
        self.calls = 0
        self.required_token: str | None = None

    def live_trials(self) -> list[TrialSummary]:
        return [TrialSummary(v.trial_id, v.label) for v in
                sorted(self.views.values(), key=lambda v: -v.trial_id) if v.state == "running"]

    def trial(self, trial_id: int) -> TrialView | None:
        self.calls += 1
        return self.views.get(trial_id)

    def may_watch(self, session_token: str | None) -> bool:
        """In-memory demo trials have no accounts: with ``required_token`` unset, anyone."""
        return self.required_token is None or session_token == self.required_token


def measurement_payload(channels: dict[str, np.ndarray], fs: float, plot_hz: float = 25.0
                        ) -> dict[str, Any]:
    """The trial engine's ``measurement`` payload for a chunk of plant channels (rad → deg)."""
    return plot_payload(channels, fs, plot_hz)


class Walker:
    """Streams the demo subject on the virtual Lokomat as ``measurement`` events (a thread)."""

    def __init__(self, feed: DemoFeed, trial_id: int = 1, speedup: float = 1.0,
                 chunk_s: float = 0.2, seed: int = 3) -> None:

        self.trial_id, self.speedup, self.chunk_s = trial_id, speedup, chunk_s
        settings = feed.views[trial_id].settings
        self.plant = VirtualLokomat(feed.body, as_array([settings[k] for k in SETTING_KEYS]),
                                    seed=seed, start_steady=True)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gaitloop-demo-walker",
                                        daemon=True)

    def start(self) -> Walker:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:

        fs = self.plant.config.sample_rate
        n = round(self.chunk_s * fs)
        t0, produced = time.monotonic(), 0
        while not self._stop.is_set():
            block = self.plant.advance(n)
            produced += n
            events.publish_ephemeral(events.trial_stream(self.trial_id), "measurement",
                                     measurement_payload(block.channels, fs))
            self._stop.wait(max(0.0, t0 + produced / fs / self.speedup - time.monotonic()))


def main(argv: list[str] | None = None) -> None:

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8081)
    ap.add_argument("--device", choices=("virtual", "external"), default="virtual")
    args = ap.parse_args(argv)
    feed = DemoFeed(device=args.device)
    viewer = TrialViewer(feed, host=args.host, port=args.port)
    if not viewer.start():
        raise SystemExit(f"port {args.port} is taken")
    walker = Walker(feed).start()
    print(viewer_url(args.host, viewer.port, 1))
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        walker.stop()
        viewer.close()


if __name__ == "__main__":
    main()
