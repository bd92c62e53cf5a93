"""A realistic synthetic trial, reproducible by seed.

The true heading has straight legs joined by turns, with a yaw oscillation on top, and starts near
north so that it crosses 0°/360°. Each sensor adds its own random error (normal, or uniform
U(-sqrt(3) sigma, sqrt(3) sigma)), white or correlated in time: AR(1) with a time constant tau
(rho = exp(-dt/tau) between samples, the marginal law unchanged), and the TS can add a Schuler
oscillation (period 84.4 min, random phase). The TS adds a bias per run, a thermal-stabilization
transient at the start and a slow drift, and can lag the true heading. Outliers and dropouts are
optional.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .run import Run
from .units import wrap360

SQRT3 = math.sqrt(3.0)
SCHULER_PERIOD_S = 84.4 * 60.0


@dataclass(frozen=True)
class RunSpec:
    name: str
    duration_s: float = 3600.0
    rate_hz: float = 10.0
    sigma_ts: float = 0.07  # degrees
    sigma_rs: float = 0.08
    ts_model: str = "normal"
    rs_model: str = "normal"
    bias: float = 0.0  # TS systematic error a (degrees)
    transient_amp: float = 0.0  # thermal-stabilization transient b·exp(-t/tau) at the start (degrees)
    transient_tau_s: float = 300.0
    drift_per_h: float = 0.0  # slow linear drift of the TS error (degrees per hour)
    lag_s: float = 0.0  # TS reports the true heading of lag_s seconds earlier
    outlier_fraction: float = 0.0  # fraction of TS samples replaced by gross errors
    outlier_size: float = 2.0  # degrees
    dropout_fraction: float = 0.0  # fraction of samples missing (NaN in the TS)
    start_heading: float = 355.0
    yaw_amp: float = 1.5  # degrees
    yaw_period_s: float = 9.0
    seed: int = 0
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    tau_ts_s: float = 0.0  # AR(1) time constant of the TS random error (0: white)
    tau_rs_s: float = 0.0  # AR(1) time constant of the RS random error (0: white)
    schuler_amp: float = 0.0  # amplitude (degrees) of a Schuler oscillation of the TS error (adds amp²/2)


def true_heading(
    t: np.ndarray, rng: np.random.Generator, start: float, yaw_amp: float, yaw_period_s: float
) -> np.ndarray:
    """Unwrapped true heading (degrees): legs of 5-15 min joined by 1-3 °/s turns, plus yaw."""
    t_end = float(t[-1]) if t.size else 0.0
    knots_t = [0.0]
    knots_h = [start]
    tt, h = 0.0, start
    while tt < t_end + 1.0:
        tt += float(rng.uniform(300.0, 900.0))  # straight leg
        knots_t.append(tt)
        knots_h.append(h)
        turn = float(rng.uniform(30.0, 180.0)) * (1 if rng.random() < 0.5 else -1)
        rate = float(rng.uniform(1.0, 3.0))
        tt += abs(turn) / rate
        h += turn
        knots_t.append(tt)
        knots_h.append(h)
    base = np.interp(t, knots_t, knots_h)
    phase = float(rng.uniform(0, 2 * math.pi))
    return base + yaw_amp * np.sin(2 * math.pi * t / yaw_period_s + phase)


def _errors(
    rng: np.random.Generator, model: str, sigma: float, n: int, tau_s: float = 0.0, rate_hz: float = 1.0
) -> np.ndarray:
    if tau_s <= 0:
        if model == "uniform":
            return rng.uniform(-SQRT3 * sigma, SQRT3 * sigma, n)
        return rng.normal(0.0, sigma, n)
    # Stationary AR(1) from the first sample: z_0 ~ N(0, 1), z_i = rho z_(i-1) + sqrt(1 - rho^2) w_i.
    from scipy.signal import lfilter  # scipy.signal loads scipy.stats: only when simulating

    rho = math.exp(-1.0 / (rate_hz * tau_s))
    w = rng.standard_normal(n)
    w[1:] *= math.sqrt(-math.expm1(-2.0 / (rate_hz * tau_s)))
    z = lfilter([1.0], [1.0, -rho], w)
    if model == "uniform":
        # the normal's probability integral transform: uniform marginal, still correlated
        from scipy import special

        return SQRT3 * sigma * (2.0 * special.ndtr(z) - 1.0)
    return sigma * z


def simulate_run(spec: RunSpec, t_epoch0: float | None = 1_714_550_400.0) -> Run:
    rng = np.random.default_rng(spec.seed)
    n = round(spec.duration_s * spec.rate_hz)
    t = np.arange(n, dtype=np.float64) / spec.rate_hz
    # One fine grid for the truth so the lagged TS sees the same trajectory.
    fine_t = np.arange(-abs(spec.lag_s) - 1.0, spec.duration_s + 1.0, 0.02)
    fine_h = true_heading(fine_t - fine_t[0], rng, spec.start_heading, spec.yaw_amp, spec.yaw_period_s)
    truth = np.interp(t, fine_t, fine_h)
    truth_lagged = np.interp(t - spec.lag_s, fine_t, fine_h) if spec.lag_s else truth
    e_ts = _errors(rng, spec.ts_model, spec.sigma_ts, n, spec.tau_ts_s, spec.rate_hz)
    e_rs = _errors(rng, spec.rs_model, spec.sigma_rs, n, spec.tau_rs_s, spec.rate_hz)
    systematic = (
        spec.bias + spec.transient_amp * np.exp(-t / spec.transient_tau_s) + spec.drift_per_h * t / 3600.0
    )
    ts = truth_lagged + systematic + e_ts
    rs = truth + e_rs
    if spec.outlier_fraction > 0:
        k = rng.random(n) < spec.outlier_fraction
        ts[k] += rng.choice([-1.0, 1.0], int(k.sum())) * spec.outlier_size
    if spec.dropout_fraction > 0:
        k = rng.random(n) < spec.dropout_fraction
        ts[k] = np.nan
    if spec.schuler_amp:
        # drawn last, so runs without the oscillation keep their random stream (and the demo files)
        phase = float(rng.uniform(0.0, 2.0 * math.pi))
        ts += spec.schuler_amp * np.sin(2.0 * math.pi * t / SCHULER_PERIOD_S + phase)
    source = {"simulated": {k: v for k, v in spec.__dict__.items() if k != "extra"}}
    return Run(spec.name, t, wrap360(ts), wrap360(rs), t_epoch0=t_epoch0, source=source)


#: The demo trial: a GOOD, an UNDECIDED and a BAD run under DEMO_SETTINGS (sigma_max 0.10°,
#: sigma_ref,max 0.08°, M = 0.7, P = 0.997, variant C, 900 s trim), and a GOOD one whose
#: correlated errors leave D̃x few effective degrees of freedom (the verdict's risk is high).
DEMO_SPECS: tuple[RunSpec, ...] = (
    RunSpec(
        "run1",
        sigma_ts=0.070,
        sigma_rs=0.078,
        bias=0.15,
        transient_amp=0.8,
        drift_per_h=0.0,
        seed=101,
        start_heading=352.0,
        notes="TS well within its norm (σ = 0.070°, bias +0.15°): expected GOOD",
    ),
    RunSpec(
        "run2",
        sigma_ts=0.092,
        sigma_rs=0.080,
        bias=-0.05,
        transient_amp=0.6,
        seed=202,
        start_heading=8.0,
        notes="TS just within its norm (σ = 0.092°): lands in the dead zone, expected UNDECIDED",
    ),
    RunSpec(
        "run3",
        sigma_ts=0.130,
        sigma_rs=0.080,
        bias=0.30,
        transient_amp=1.0,
        lag_s=0.0,
        outlier_fraction=2e-4,
        seed=303,
        start_heading=340.0,
        notes="TS out of its norm (σ = 0.130°, bias +0.30°, a few outliers): expected BAD",
    ),
    RunSpec(
        "run4",
        sigma_ts=0.075,
        sigma_rs=0.080,
        bias=-0.10,
        transient_amp=0.5,
        tau_ts_s=900.0,
        schuler_amp=0.04,
        seed=402,
        start_heading=12.0,
        notes=(
            "TS within its norm but with strongly correlated errors (AR(1), τ = 900 s, and a 0.04° "
            "Schuler oscillation): GOOD by the paper, yet with so few effective degrees of freedom "
            "that the risk warning shows"
        ),
    ),
)

DEMO_SETTINGS: dict[str, Any] = {
    "norms": {"sigma_max": 0.10, "sigma_ref_max": 0.08},
    "m": 0.7,
    "p": 0.997,
    "ts_model": "normal",
    "rs_model": "normal",
    "variant": "C",
    "units": "deg",
    "trim_start": 900.0,
    "detrend": "none",
}


def demo_runs(scale: float = 1.0) -> list[Run]:
    """The demo trial's runs (scale shortens them for tests)."""
    return [simulate_run(replace(s, duration_s=s.duration_s * scale)) for s in DEMO_SPECS]


# --- a three-sensor ship log (issue 12): one gyro, two GNSS-aided INS with partly shared errors ---


@dataclass(frozen=True)
class ShipLogSpec:
    """A gyrocompass at 5 Hz (Schuler oscillation, white noise, a small lag) and two GNSS-aided INS
    at 1 Hz on epochs offset by half a second, whose errors share a common part (the GNSS errors
    both are aided by): e_INS1 = c + u1, e_INS2 = k·c + u2, with c, u1, u2 independent AR(1)."""

    duration_s: float = 3600.0
    t0_posix: float = 1_714_557_600.0  # 2024-05-01T10:00:00Z
    start_heading: float = 218.0
    yaw_amp: float = 0.3
    yaw_period_s: float = 12.0
    gyro_rate_hz: float = 5.0
    gyro_offset_s: float = 0.05  # the gyro's epochs: 0.05, 0.25, ... s after the INS1 epochs
    gyro_schuler_amp: float = 0.10
    gyro_white: float = 0.03
    gyro_lag_s: float = 0.05
    gyro_bias: float = 0.10
    ins_rate_hz: float = 1.0
    ins2_offset_s: float = 0.5
    common_sigma: float = 0.03  # c: the shared GNSS-aiding error
    common_tau_s: float = 30.0
    ins2_common_gain: float = 3.0  # k
    ins1_sigma: float = 0.02  # u1
    ins2_sigma: float = 0.03  # u2
    ins_tau_s: float = 20.0
    ins2_bias: float = -0.05
    seed: int = 12

    @property
    def gyro_sigma(self) -> float:
        """The gyro's nominal error σ (Schuler amplitude²/2 plus the white noise; the lag adds a
        little in turns)."""
        return math.sqrt(self.gyro_schuler_amp**2 / 2 + self.gyro_white**2)

    @property
    def ins1_total(self) -> float:
        return math.sqrt(self.common_sigma**2 + self.ins1_sigma**2)

    @property
    def ins2_total(self) -> float:
        return math.sqrt((self.ins2_common_gain * self.common_sigma) ** 2 + self.ins2_sigma**2)


@dataclass(frozen=True, eq=False)
class SimChannel:
    name: str  # the NMEA address: HEHDT, INHDT, GPHDT
    t: np.ndarray  # POSIX seconds
    heading: np.ndarray  # degrees [0, 360)
    error: np.ndarray  # heading − true heading at t (degrees), the simulated error


def simulate_ship_log(spec: ShipLogSpec = ShipLogSpec()) -> dict[str, SimChannel]:
    """The three channels (gyro HEHDT, INS1 INHDT, INS2 GPHDT) with their simulated errors."""
    rng = np.random.default_rng(spec.seed)
    fine_t = np.arange(-2.0, spec.duration_s + 2.0, 0.01)
    fine_h = true_heading(fine_t + 2.0, rng, spec.start_heading, spec.yaw_amp, spec.yaw_period_s)

    def truth(t: np.ndarray) -> np.ndarray:
        return np.interp(t, fine_t, fine_h)

    # the shared INS error c on a 1 Hz grid, read at each INS's epochs
    n_ins = round(spec.duration_s * spec.ins_rate_hz)
    grid = np.arange(-1, n_ins + 1) / spec.ins_rate_hz
    c = _errors(rng, "normal", spec.common_sigma, grid.size, spec.common_tau_s, spec.ins_rate_hz)
    t1 = np.arange(n_ins) / spec.ins_rate_hz
    t2 = t1 + spec.ins2_offset_s
    t2 = t2[t2 < spec.duration_s]
    e1 = np.interp(t1, grid, c) + _errors(rng, "normal", spec.ins1_sigma, t1.size, spec.ins_tau_s, 1.0)
    e2 = spec.ins2_common_gain * np.interp(t2, grid, c) + _errors(
        rng, "normal", spec.ins2_sigma, t2.size, spec.ins_tau_s, 1.0
    )
    e2 = e2 + spec.ins2_bias
    tg = spec.gyro_offset_s + np.arange(round(spec.duration_s * spec.gyro_rate_hz)) / spec.gyro_rate_hz
    tg = tg[tg < spec.duration_s]
    phase = float(rng.uniform(0.0, 2.0 * math.pi))
    eg = (
        spec.gyro_bias
        + spec.gyro_schuler_amp * np.sin(2.0 * math.pi * tg / SCHULER_PERIOD_S + phase)
        + rng.normal(0.0, spec.gyro_white, tg.size)
    )
    # the lag: the gyro reports the heading of gyro_lag_s earlier; its error includes that
    eg = eg + truth(tg - spec.gyro_lag_s) - truth(tg)
    out = {}
    for name, t, e in (("HEHDT", tg, eg), ("INHDT", t1, e1), ("GPHDT", t2, e2)):
        out[name] = SimChannel(name, t + spec.t0_posix, wrap360(truth(t) + e), e)
    return out
