"""The virtual Lokomat: settings in, robot signals out (docs/simulator.md, "Plant").

Guidance is 100 % (a stiff position servo), so the measured angles follow the reference curves and
the information about the human is in the torques. Per leg the actuator torque is

    τ = τ_passive + τ_load − τ_tone + τ_shear + τ_drag + noise

* τ_passive: gravity and inertia of leg + orthosis on the reference (swing; reduced in stance);
* τ_load: the orthosis's share of holding the unsupported body weight (M − BWS)·g in stance,
  through the contact Jacobian, larger when the knee buckles; modulated by bouncing;
* τ_tone: the passive subject's residual tone pulling towards its own preferred curve (the
  subject's physiological curve at this speed plus a per-subject shape), Jezernik et al. 2004;
* τ_shear: stick–slip shear between belt and foot, F_x = clip(k_s·δ, ±μF_n), δ the mismatch between
  belt travel and the orthosis's contact-point travel since heel strike (Lünenburger et al. 2007);
* τ_drag: toe–belt contact in swing when the toe clearance is lost;
* stride-to-stride variability (per-stride tone gain, friction, clearance, bounce) and sensor noise.

After a setting change the reference ramps over ``ramp_s`` and the subject's tone decays from an
elevated level with τ ≈ 6 strides (the transient). Signals are generated as a pure function of the
sample index within a setting segment, with randomness drawn from counter-based blocks, so that a
recording streamed in chunks equals the same recording produced at once.

The virtual Lokomat is a :class:`gaitloop.core.runner.Plant` (``walk``, and ``ground_truth`` from
:mod:`gaitloop.sim.ground_truth`), so the core's closed loop runs it.
"""

from __future__ import annotations

import time as _time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from gaitloop.core.settings import SETTINGS, as_array
from gaitloop.core.signals import Recording, channel_name

from .dynamics import contact_jacobian, leg_parameters, load_weight, passive_torques
from .ground_truth import ground_truth
from .observables import _calibration, _preferred_at, _swing_geometry, observe
from .physiology import (
    C_GRID,
    HS_GI,
    IDX,
    K_ORTHOSIS_HZ,
    ROLL_OVER,
    leg_geometry,
    stance_fraction,
    v_hat,
)
from .subjects import G, Subject
from .templates import template

__all__ = ["PlantConfig", "SampleBlock", "VirtualLokomat", "concat_blocks"]

_NOISE_BLOCK = 1024  # samples per noise block
_STRIDE_BLOCK = 64  # strides per block of stride-level random effects
_LUT_GRID = np.linspace(0.0, 100.0, 4001)  # clinical % GC grid of the template lookup tables


def _lookup(table: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Linear interpolation of periodic tables (rows) sampled on _LUT_GRID at c ∈ [0, 100)."""
    x = c * ((len(_LUT_GRID) - 1) / 100.0)
    i = np.minimum(x.astype(int), len(_LUT_GRID) - 2)
    a = x - i
    return table[..., i] * (1.0 - a) + table[..., i + 1] * a


@dataclass(frozen=True)
class PlantConfig:
    """Free parameters of the plant [PROP]."""

    sample_rate: float = 200.0
    ramp_s: float = 2.0  # reference ramp after a setting change
    adapt_strides: float = 6.0  # τ of the subject's transient
    transient_gain: float = 1.5  # extra tone right after a change
    angle_noise_deg: float = 0.15
    torque_noise_nm: float = 0.7
    robot_stiffness: float = 2000.0  # N·m/rad, tracking error = τ_int / K
    drag_stiffness: float = 20000.0  # N/m, toe–belt contact
    stride_gain_sd: float = 0.10
    k_harness: float = 15000.0  # N/m
    bounce_damping: float = 0.2


@dataclass
class SampleBlock:
    """Consecutive samples of all channels, starting at absolute sample ``start`` of the plant."""

    start: int
    sample_rate: float
    channels: dict[str, np.ndarray]

    @property
    def n(self) -> int:
        return len(self.channels["gait_index"])


def concat_blocks(blocks: list[SampleBlock]) -> Recording:
    """Join consecutive blocks into a Recording with time from 0."""
    keys = blocks[0].channels.keys()
    chans = {k: np.concatenate([b.channels[k] for b in blocks]) for k in keys}
    return Recording(blocks[0].sample_rate, chans)


@dataclass
class _Segment:
    start: int  # absolute sample index of the change
    seg_id: int
    u_from: np.ndarray
    u_to: np.ndarray
    phi0: float  # gait phase (strides) at the change
    cache: dict = field(default_factory=dict)


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(k) for k in key]))


class VirtualLokomat:
    """A virtual Lokomat with one subject attached.

    Args:
        subject: the virtual subject.
        settings: initial physical settings (7,) or mapping by key; snapped to the device grid.
        seed: integer seed; all randomness is derived from it.
        config: plant parameters (sample rate 200 Hz by default, ≥ 100 Hz).
        start_steady: True to start in steady state (no transient for the initial settings).
    """

    def __init__(
        self,
        subject: Subject,
        settings,
        *,
        seed: int,
        config: PlantConfig | None = None,
        start_steady: bool = False,
    ) -> None:
        self.subject = subject
        self.config = config or PlantConfig()
        if self.config.sample_rate < 100.0:
            raise ValueError("sample rate must be at least 100 Hz")
        self.seed = int(seed)
        self.clock = 0
        self._legs = leg_parameters(subject)
        u = self._snap(settings)
        self._segments: list[_Segment] = [
            _Segment(0, 0, u.copy(), u, float(_rng(self.seed, 99).random()))
        ]
        self._steady_start = start_steady

    # --- settings ---------------------------------------------------------------------------
    @staticmethod
    def _snap(settings) -> np.ndarray:
        arr = as_array(settings)
        return np.array([s.quantise(float(v)) for s, v in zip(SETTINGS, arr, strict=True)])

    @property
    def settings(self) -> np.ndarray:
        """The current target settings (7,), physical."""
        return self._segments[-1].u_to.copy()

    @property
    def time_s(self) -> float:
        return self.clock / self.config.sample_rate

    def set_settings(self, settings) -> None:
        """Apply new settings now; the reference ramps to them and a transient follows."""
        seg = self._segments[-1]
        n = self.clock - seg.start
        u_now = self._settings_at(seg, np.array([n]))[0]
        phi = float(self._phase(seg, np.array([n]))[0])
        self._segments.append(
            _Segment(self.clock, seg.seg_id + 1, u_now, self._snap(settings), phi)
        )

    # --- generation ---------------------------------------------------------------------------
    def _ramp(self, n: np.ndarray) -> np.ndarray:
        t = n / self.config.sample_rate
        return np.clip(t / self.config.ramp_s, 0.0, 1.0)

    def _settings_at(self, seg: _Segment, n: np.ndarray) -> np.ndarray:
        r = self._ramp(n)[:, None]
        return seg.u_from[None, :] + r * (seg.u_to - seg.u_from)[None, :]

    def _phase(self, seg: _Segment, n: np.ndarray) -> np.ndarray:
        """Gait phase in strides (exact integral of f = k_o·o over the linear ramp)."""
        t = n / self.config.sample_rate
        T = self.config.ramp_s
        f0 = K_ORTHOSIS_HZ * seg.u_from[IDX["orthosis_speed"]]
        f1 = K_ORTHOSIS_HZ * seg.u_to[IDX["orthosis_speed"]]
        tt = np.minimum(t, T)
        return seg.phi0 + f0 * tt + (f1 - f0) * tt**2 / (2 * T) + f1 * np.maximum(t - T, 0.0)

    def _segment_constants(self, seg: _Segment) -> dict:
        if seg.cache:
            return seg.cache
        s, u = self.subject, seg.u_to
        pref = np.array(_preferred_at(s, round(float(u[IDX["speed"]]), 3)))
        obs = observe(s, u)
        toe, _ = _swing_geometry(s, u)
        toe_cal, _ = _calibration(s)
        d_st = 100.0 * stance_fraction(v_hat(s, u[IDX["speed"]]))
        tpl = template(v_hat(s, u[IDX["speed"]]))
        grid = _LUT_GRID
        cc = 2.0 * np.pi * np.multiply.outer(grid, np.arange(1, 4)) / 100.0
        shapes = []
        for side_i in range(2):
            sh = s.shape[side_i]
            shapes.append(
                (
                    np.cos(cc) @ sh[0, 0] + np.sin(cc) @ sh[0, 1] + s.side_offset[side_i, 0],
                    np.cos(cc) @ sh[1, 0] + np.sin(cc) @ sh[1, 1] + s.side_offset[side_i, 1],
                )
            )
        seg.cache.update(
            tpl=tpl,
            lut=np.stack([tpl.hip(grid), tpl.hip(grid, 1), tpl.hip(grid, 2),
                          tpl.knee(grid), tpl.knee(grid, 1), tpl.knee(grid, 2)]),
            shapes=shapes,
            hs_angles=(float(tpl.hip(np.zeros(1))[0]), float(tpl.knee(np.zeros(1))[0])),
            pref=pref,
            obs=obs,
            toe_m=toe + toe_cal,
            stance_pct=d_st,
            buckle=obs["buckling"],
            bounce=obs["bouncing"],
        )
        return seg.cache

    def _stride_effects(self, seg: _Segment, k: np.ndarray) -> dict[str, np.ndarray]:
        """Per-stride random effects (standard normal) for stride numbers k ≥ 0 of the segment."""
        b = k // _STRIDE_BLOCK
        b0, b1 = int(b.min()), int(b.max())
        table = np.concatenate(
            [_rng(self.seed, seg.seg_id, 1, i).normal(size=(5, _STRIDE_BLOCK)) for i in range(b0, b1 + 1)],
            axis=1,
        )
        z = table[:, k - b0 * _STRIDE_BLOCK]
        return {"gain": z[0], "mu": z[1], "clear": z[2], "bounce": z[3], "hip": z[4]}

    def _noise(self, seg: _Segment, n: np.ndarray, channels: int) -> np.ndarray:
        b0, b1 = int(n[0] // _NOISE_BLOCK), int(n[-1] // _NOISE_BLOCK)
        parts = [_rng(self.seed, seg.seg_id, 2, b).normal(size=(channels, _NOISE_BLOCK)) for b in range(b0, b1 + 1)]
        z = np.concatenate(parts, axis=1)
        return z[:, n - b0 * _NOISE_BLOCK]

    def _generate(self, seg: _Segment, n: np.ndarray) -> dict[str, np.ndarray]:
        cfg, s, lp = self.config, self.subject, self._legs
        k_ = self._segment_constants(seg)
        pref = k_["pref"]
        u = self._settings_at(seg, n)
        phi = self._phase(seg, n)
        f = K_ORTHOSIS_HZ * u[:, IDX["orthosis_speed"]]
        gi = 100.0 * np.mod(phi, 1.0)
        t_seg = n / cfg.sample_rate
        transient = 1.0 + cfg.transient_gain * np.exp(-(t_seg * f) / cfg.adapt_strides)
        if self._steady_start and seg.seg_id == 0:
            transient = np.ones_like(t_seg)
        noise = self._noise(seg, n, 8)
        out: dict[str, np.ndarray] = {"gait_index": gi}
        v = u[:, IDX["speed"]] / 3.6
        load_total = np.maximum(s.mass_kg - u[:, IDX["bws"]], 0.0) * G
        stance_pct = k_["stance_pct"]
        for side_i, side in enumerate(("left", "right")):
            gi_side = gi if side == "right" else np.mod(gi + 50.0, 100.0)
            c = np.mod(gi_side - HS_GI, 100.0)
            # stride counted from this leg's heel strike
            stride = np.floor(phi + (0.5 if side == "left" else 0.0) - HS_GI / 100.0).astype(int)
            eff = self._stride_effects(seg, np.maximum(stride + 1, 0))
            var = s.variability
            sh, dsh, ddsh, sk, dsk, ddsk = _lookup(k_["lut"], c)
            dcdt = 100.0 * f
            A_h, o_h = u[:, IDX["hip_rom"]], u[:, IDX["hip_offset"]]
            A_k, o_k = u[:, IDX["knee_rom"]], u[:, IDX["knee_offset"]]
            hip = np.radians(o_h + A_h * sh)
            knee = np.radians(o_k + A_k * sk)
            dhip = np.radians(A_h * dsh) * dcdt
            dknee = np.radians(A_k * dsk) * dcdt
            ddhip = np.radians(A_h * ddsh) * dcdt**2
            ddknee = np.radians(A_k * ddsk) * dcdt**2
            # the subject's preferred curve at this speed, with its own shape and side offsets
            d_h, d_k = _lookup(np.stack(k_["shapes"][side_i]), c)
            hip_p = np.radians(pref[IDX["hip_offset"]] + pref[IDX["hip_rom"]] * sh + d_h)
            knee_p = np.radians(pref[IDX["knee_offset"]] + pref[IDX["knee_rom"]] * sk + d_k)
            gain = transient * (1.0 + cfg.stride_gain_sd * var * eff["gain"])
            tone_h = -np.degrees(1.0) * s.tone_hip * gain * (hip_p - hip)
            tone_k = -np.degrees(1.0) * s.tone_knee * gain * (knee_p - knee)
            # stance load with bouncing after each heel strike
            w = load_weight(c, stance_pct)
            t_hs = c / dcdt  # s since this leg's heel strike
            f_b = np.sqrt(cfg.k_harness / np.maximum(load_total / G, 5.0)) / (2 * np.pi)
            zeta = cfg.bounce_damping
            amp = np.clip(2.0 * k_["bounce"], 0.0, 0.8) * (1.0 + 0.2 * var * eff["bounce"])
            bounce = amp * np.exp(-zeta * 2 * np.pi * f_b * t_hs) * np.sin(2 * np.pi * f_b * t_hs)
            f_n = load_total * w * (1.0 + bounce)
            p_pass_h, p_pass_k = passive_torques(lp, hip, knee, ddhip, ddknee)
            swing_share = 1.0 - w
            dx_h, dx_k, dy_h, dy_k = contact_jacobian(lp, hip, knee)
            # stance load: the ground reaction points roughly from the contact to the hip, so the
            # hip sees only the COP progression and the knee the lever of its flexion
            share = s.robot_load_share * (1.0 + 3.0 * k_["buckle"])
            reach = np.sqrt(lp.l1**2 + lp.l2**2 + 2 * lp.l1 * lp.l2 * np.cos(knee))
            lever_k = lp.l1 * lp.l2 * np.sin(knee) / reach
            load_h = -share * f_n * 0.15 * dy_h
            load_k = share * f_n * lever_k * (1.0 + 2.0 * k_["buckle"])
            # shear: belt travel minus orthosis contact travel since heel strike
            x_a, _ = leg_geometry(s, np.degrees(hip), np.degrees(knee))
            x_hs, _ = leg_geometry(s, o_h + A_h * k_["hs_angles"][0], o_k + A_k * k_["hs_angles"][1])
            frac = np.clip(c / stance_pct, 0.0, 1.0)
            provided = (x_hs - x_a) + ROLL_OVER * s.foot_m * frac
            delta = v * t_hs - provided
            mu = s.friction * (1.0 + 0.05 * var * eff["mu"])
            f_x = -np.clip(s.cuff_stiffness * delta, -mu * f_n, mu * f_n) * (w > 0)
            shear_h, shear_k = share * f_x * dx_h, share * f_x * dx_k
            # toe–belt contact in swing where clearance is lost
            toe = np.interp(c, C_GRID, k_["toe_m"], period=100.0) + 0.003 * var * eff["clear"]
            pen = np.clip(-toe, 0.0, None) * (w == 0)
            f_c = cfg.drag_stiffness * pen
            drag_h = s.robot_load_share * (-mu * f_c * dx_h + f_c * dy_h)
            drag_k = s.robot_load_share * (-mu * f_c * dx_k + f_c * dy_k)
            tau_h = swing_share * p_pass_h + 0.3 * w * p_pass_h + load_h - tone_h + shear_h + drag_h
            tau_k = swing_share * p_pass_k + 0.3 * w * p_pass_k + load_k - tone_k + shear_k + drag_k
            tau_h = tau_h + cfg.torque_noise_nm * noise[4 * side_i + 0]
            tau_k = tau_k + cfg.torque_noise_nm * noise[4 * side_i + 1]
            buckle_flex = np.radians(3.0) * min(k_["buckle"] / 0.3, 1.5) * w
            ang_h = hip + tau_h / cfg.robot_stiffness + np.radians(cfg.angle_noise_deg) * noise[4 * side_i + 2]
            ang_k = (
                knee
                + tau_k / cfg.robot_stiffness
                + buckle_flex
                + np.radians(cfg.angle_noise_deg) * noise[4 * side_i + 3]
            )
            out[channel_name("hip", "angle", side)] = ang_h
            out[channel_name("hip", "torque", side)] = tau_h
            out[channel_name("hip", "power", side)] = tau_h * dhip
            out[channel_name("knee", "angle", side)] = ang_k
            out[channel_name("knee", "torque", side)] = tau_k
            out[channel_name("knee", "power", side)] = tau_k * dknee
        return out

    def samples(self, start: int, n: int) -> dict[str, np.ndarray]:
        """Channels for absolute samples [start, start + n) (must lie in the current segment)."""
        seg = self._segments[-1]
        if start < seg.start:
            raise ValueError("samples before the last setting change are no longer available")
        idx = np.arange(start - seg.start, start - seg.start + n)
        return self._generate(seg, idx)

    def advance(self, n: int) -> SampleBlock:
        """Produce the next ``n`` samples and move the clock."""
        block = SampleBlock(self.clock, self.config.sample_rate, self.samples(self.clock, n))
        self.clock += n
        return block

    def record(self, duration_s: float) -> Recording:
        """Walk for ``duration_s`` seconds from now and return the recording (time from 0)."""
        n = int(round(duration_s * self.config.sample_rate))
        return concat_blocks([self.advance(n)])

    # --- the core Plant protocol (gaitloop.core.runner) ---------------------------------------
    def walk(self, settings, seconds: float) -> Recording:
        """Apply ``settings`` (7,) physical and walk ``seconds`` s from now
        (:class:`gaitloop.core.runner.Plant`): :meth:`set_settings`, then :meth:`record`."""
        self.set_settings(settings)
        return self.record(seconds)

    def ground_truth(self, settings) -> float:
        """The simulator's ground-truth index of the subject's gait at ``settings`` (7,)
        (:mod:`gaitloop.sim.ground_truth`; lower is better)."""
        return ground_truth(self.subject, as_array(settings)).index

    def stream(
        self, duration_s: float, chunk_s: float = 0.5, *, realtime: bool = False, speedup: float = 1.0
    ) -> Iterator[SampleBlock]:
        """Yield the next ``duration_s`` seconds in chunks of ``chunk_s``; with ``realtime`` the
        generator sleeps so that chunks arrive at ``speedup`` × real time."""
        total = int(round(duration_s * self.config.sample_rate))
        step = max(1, int(round(chunk_s * self.config.sample_rate)))
        t0 = _time.monotonic()
        done = 0
        while done < total:
            n = min(step, total - done)
            block = self.advance(n)
            done += n
            if realtime:
                due = t0 + done / self.config.sample_rate / speedup
                delay = due - _time.monotonic()
                if delay > 0:
                    _time.sleep(delay)
            yield block
