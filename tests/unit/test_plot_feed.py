"""PlotFeed: one live-plot event per chunk at real time, merged events at a high speed-up,
every sample in order either way, each event small enough for one PostgreSQL NOTIFY."""

from __future__ import annotations

from gaitloop.core.signals import PLOT_CHANNELS, plot_payload
from gaitloop.runtime.events import MAX_NOTIFY_BYTES, encode_payload
from gaitloop.runtime.plot_feed import PlotFeed
from gaitloop.sim.physiology import ipg_settings
from gaitloop.sim.plant import VirtualLokomat
from gaitloop.sim.subjects import sample_subjects

CHUNK_S = 0.5


class _Clock:
    """Wall time advanced by hand, s."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _chunks(n: int) -> tuple[list[dict], float]:
    subject = sample_subjects(1, 5)[0]
    plant = VirtualLokomat(subject, ipg_settings(subject), seed=2)
    fs = plant.config.sample_rate
    return [plant.advance(int(CHUNK_S * fs)).channels for _ in range(n)], fs


def _walk(speedup: float, n: int = 120) -> tuple[list[dict], list[dict]]:
    """(payloads sent, per-chunk plot payloads) for n chunks delivered at ``speedup``."""
    chunks, fs = _chunks(n)
    clock = _Clock()
    feed = PlotFeed(25.0, min_interval_s=0.1, max_samples=100, clock=clock)
    sent = []
    for i, ch in enumerate(chunks):
        out = feed.push(ch, fs, step=i // 40, progress=round(i / n, 3))
        if out is not None:
            sent.append(out)
        clock.now += CHUNK_S / speedup
    return sent, [plot_payload(ch, fs, 25.0) for ch in chunks]


def test_at_real_time_every_chunk_goes_out_as_it_comes_with_its_own_meta() -> None:
    sent, single = _walk(speedup=1.0, n=12)
    assert len(sent) == 12
    for i, (out, one) in enumerate(zip(sent, single, strict=True)):
        assert {k: out[k] for k in one} == one
        assert out["step"] == 0 and out["progress"] == round(i / 12, 3)


def test_at_200x_chunks_merge_into_fewer_events_and_no_sample_is_lost_or_reordered() -> None:
    sent, single = _walk(speedup=200.0)
    assert len(sent) < len(single) / 5  # 120 chunks in 0.3 s of wall time
    delivered = sum(len(p["gait_index"]) for p in sent)
    for name in PLOT_CHANNELS:
        merged = [v for p in sent for v in p[name]]
        expected = [v for one in single for v in one[name]]
        assert merged == expected[:delivered]  # the same samples, in order
    waiting = sum(len(s["gait_index"]) for s in single) - delivered
    assert waiting < 100 + len(single[-1]["gait_index"])  # at most one payload still waits
    assert all(len(p["gait_index"]) >= 100 for p in sent[1:])  # full, except the very first
    assert all(len(encode_payload(p).encode()) < MAX_NOTIFY_BYTES - 500 for p in sent)
    assert sent[-1]["step"] == 2  # a merged payload carries the latest chunk's meta


def test_a_new_sample_rate_never_shares_a_payload() -> None:
    chunks, fs = _chunks(3)
    clock = _Clock()
    feed = PlotFeed(25.0, min_interval_s=10.0, clock=clock)
    assert feed.push(chunks[0], fs) is not None  # the first chunk goes out at once
    assert feed.push(chunks[1], fs) is None  # waits: within the interval
    third = {k: v[::3] for k, v in chunks[2].items()}
    out = feed.push(third, fs / 3)
    assert plot_payload(third, fs / 3)["rate_hz"] != plot_payload(chunks[1], fs)["rate_hz"]
    assert out is not None and out["rate_hz"] == plot_payload(chunks[1], fs)["rate_hz"]
    assert out["gait_index"] == plot_payload(chunks[1], fs)["gait_index"]
