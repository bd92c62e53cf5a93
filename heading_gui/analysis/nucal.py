"""The allowance for ν̂'s own error, by a parametric bootstrap (issue 24, item 2).

ν̂ of D̃x is estimated from the run's own autocorrelation, from the same few independent stretches
it counts, and it errs together with D̃x: a run that wandered little has a small D̃x and a
short-looking autocorrelation, so a large ν̂ where D̃x is low. Put in a χ² posterior at face value
it makes a GOOD at the GOOD limit look safe too often.

The allowance: ν_eff = ν̂²/(ν̂ + κ), with κ ≥ 0 found for each run by a parametric bootstrap.
Gaussian series with the run's estimated autocorrelation (circulant embedding, as the operating
characteristic's Monte Carlo; a long run on shorter series spanning the same duration in
correlation times, so about the same ν) are put through the same
estimator as the run — mean and drift removed, ρ̂_k, the cutoff, the exact bias b̂ and ν̂ — and
each gets the figure the run would report for a true variance at the limit,

    U_j(κ, s) = F_ν'(ν'·D̃x_j/(s·b̂_j·D)),   ν' = ν̂_j²/(ν̂_j + κ),

the probability the run would report that its variance is above the true one: a calibrated figure
is uniform. κ is chosen, together with a scale s ≤ 1 of the variance (a run whose ν̂ is high where
D̃x is low has a b̂ too near 1 as well), so that in both tails the share of series with U_j ≤ α
(a GOOD's risk ≤ α) and with U_j ≥ 1 − α (a BAD's risk ≤ α) is at most α, for α = 1 %, 5 % and
20 %; of the calibrated pairs (κ, s) the one whose shares come closest to the α's is taken. When
none is calibrated (ν_eff down to NU_EFF_MIN), or ν̂ itself is below NU_MIN, the figures are not
available (null with a reason): too few independent stretches for the method to be calibrated.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy import special

#: The tails at which the bootstrap checks the reported figure (both sides).
ALPHAS: tuple[float, ...] = (0.01, 0.05, 0.2)
#: Below this ν̂ no figure is reported; the allowance takes ν_eff down to NU_EFF_MIN at most.
NU_MIN = 3.0
NU_EFF_MIN = 1.0


@dataclass(frozen=True, eq=False)
class Replicas:
    """Unit-variance Gaussian series with a run's autocorrelation (the parametric bootstrap)."""

    y: np.ndarray  # replicas × length, float32
    length: int
    nu_sim: float  # ν of D̃x about the mean on these series (Bartlett, as simulate_oc matches it)
    rho: np.ndarray  # the autocorrelation simulated, ρ_0..ρ_K in the series' own lags
    variance: float  # the series' true variance (1 but for the circulant's clipped eigenvalues)
    step: float  # the run's lags per simulated lag (1: the run's own length)
    seed: int


def circulant_amplitudes(rho: np.ndarray, length: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Square-root spectrum of a circulant embedding of ρ_0..ρ_K for series of `length` samples
    (negative eigenvalues, from the truncation, clipped), its size, and the autocovariance realised
    (lags 0..length − 1: its lag 0 is the series' variance)."""
    import scipy.fft as sfft

    k = rho.size - 1
    size = sfft.next_fast_len(length + k, real=True)
    c = np.zeros(size)
    c[: k + 1] = rho
    if k:
        c[size - k :] = rho[1:][::-1]
    lam = np.clip(sfft.rfft(c).real, 0.0, None)
    realised = sfft.irfft(lam, size)[:length]
    amp = np.sqrt(lam * size / 2.0)
    amp[0] = math.sqrt(lam[0] * size)
    if size % 2 == 0:
        amp[-1] = math.sqrt(lam[-1] * size)
    return amp, size, realised


@dataclass(frozen=True, eq=False)
class Embedding:
    """The circulant embedding behind Gaussian series of `length` samples with a run's autocorrelation
    (the bootstrap here and risk.simulate_oc's replicas)."""

    amp: np.ndarray  # square-root spectrum (circulant_amplitudes)
    size: int  # the circulant's size
    rho: np.ndarray  # the autocorrelation asked for, ρ_0..ρ_K in the series' own lags
    acf: np.ndarray  # the autocorrelation realised, lags 0..length − 1
    variance: float  # the series' true variance (1 but for the circulant's clipped eigenvalues)
    step: float  # the run's lags per simulated lag (1: the run's own length)
    nu_sim: float  # Bartlett's ν of D̃x about the mean on these series


def embed(n: int, rho: np.ndarray, lags: int, length: int) -> Embedding:
    """The embedding of ρ_0..ρ_lags of a run of n samples for series of `length` samples, sampled
    every (n − 1)/(length − 1) lags when length < n (the same duration in correlation times, so
    about the same ν)."""
    step = (n - 1) / (length - 1) if length > 1 else 1.0
    if length == n:
        r = rho[: max(1, min(lags, length - 1)) + 1]
    else:
        kmax = min(int(lags / step), length - 1)
        r = np.interp(np.arange(kmax + 1) * step, np.arange(rho.size), rho)
    r = np.asarray(r, dtype=np.float64)
    amp, size, realised = circulant_amplitudes(r, length)
    c0 = float(realised[0])
    kk = np.arange(1, r.size)
    acf = realised / c0 if c0 > 0 else realised
    nu_sim = (length - 1) / (1.0 + 2.0 * float(np.sum(((1.0 - kk / length) * acf[1 : r.size]) ** 2)))
    return Embedding(amp, size, r, acf, c0, step, nu_sim)


def gaussian_chunks(
    amp: np.ndarray, size: int, length: int, replicas: int, seed: int
) -> Iterator[tuple[int, int, np.ndarray]]:
    """(r0, r1, y): replicas r0..r1 − 1 of the series of spectrum `amp`, float32, drawn in chunks of
    about 2 M values (the same seed, the same series, whatever reads them)."""
    import scipy.fft as sfft

    rng = np.random.default_rng(seed)
    per_chunk = max(1, (1 << 21) // size)
    half = amp.size
    amp32 = amp.astype(np.float32)
    for r0 in range(0, replicas, per_chunk):
        r1 = min(replicas, r0 + per_chunk)
        m = r1 - r0
        z = np.empty((m, half), dtype=np.complex64)
        z.real = rng.standard_normal((m, half), dtype=np.float32)
        z.imag = rng.standard_normal((m, half), dtype=np.float32)
        z.imag[:, 0] = 0.0
        if size % 2 == 0:
            z.imag[:, -1] = 0.0
        z *= amp32
        yield r0, r1, sfft.irfft(z, size, axis=1)[:, :length]


def generate(n: int, rho: np.ndarray, lags: int, length: int, replicas: int, seed: int) -> Replicas:
    """`replicas` series of `length` samples whose autocorrelation is ρ_0..ρ_lags of a run of n
    samples (embed)."""
    e = embed(n, rho, lags, length)
    y = np.empty((replicas, length), dtype=np.float32)
    for r0, r1, chunk in gaussian_chunks(e.amp, e.size, length, replicas, seed):
        y[r0:r1] = chunk
    return Replicas(y, length, e.nu_sim, e.acf[: e.rho.size].copy(), e.variance, e.step, seed)


def cutoffs(rho: np.ndarray, n: int) -> np.ndarray:
    """risk._cutoff for each row of rho (ρ̂_0..ρ̂_(n−1) of a series of n samples), vectorised: the end
    of the first dyadic block of lags whose Σ(ρ̂_k² − v_k) is not positive, else n − 1. Block by
    block, on the rows still open: the work is that of the lags each row needs."""
    rows = rho.shape[0]
    out = np.full(rows, n - 1, dtype=np.int64)
    open_ = np.arange(rows)
    s2 = np.zeros(rows)  # Σ_(i<lo) ρ̂_i² of each row
    lo = 1
    while 2 * lo - 1 <= rho.shape[1] - 1 and open_.size:
        hi = 2 * lo - 1
        r2 = rho[open_, lo : hi + 1] ** 2
        inner = np.cumsum(r2, axis=1) - r2  # Σ_(lo<=i<k) ρ̂_i²
        running = 1.0 + 2.0 * (s2[open_, None] + inner)
        block = np.sum(r2 - running / n, axis=1)
        hit = block <= 0.0
        out[open_[hit]] = hi
        s2[open_] += r2.sum(axis=1)
        open_ = open_[~hit]
        lo *= 2
    return out


def unbiased(rho: np.ndarray, lags: np.ndarray, n: int) -> np.ndarray:
    """risk._unbiased for each row (ρ̂ to its own cutoff K, all rows with the same K), vectorised."""
    k = rho.shape[1] - 1
    s = np.sum(rho[:, 1:], axis=1)
    den = n - 2.0 * (k - s)
    b = np.where(den > 0, (1.0 + 2.0 * s) / np.where(den > 0, den, 1.0), 0.5)
    b = np.clip(b, 0.0, 0.5)[:, None]
    out = np.clip(rho * (1.0 - b) + b, -1.0, 1.0)
    out[:, 0] = 1.0
    return out


def moments_mean_rows(rho: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """quadform.moments_mean for each row of rho (all with the same cutoff K), vectorised."""
    k = rho.shape[1] - 1
    r = rho[:, 1:]
    lags = np.arange(1, k + 1, dtype=np.float64)
    tr_r2 = n + 2.0 * np.sum((n - lags) * r * r, axis=1)
    one_r_one = n + 2.0 * np.sum((n - lags) * r, axis=1)
    cs = np.concatenate((np.zeros((rho.shape[0], 1)), np.cumsum(r, axis=1)), axis=1)
    if n > 2 * k:
        edge = 1.0 + cs[:, :k] + cs[:, k : k + 1]
        r1_sq = (n - 2 * k) * (1.0 + 2.0 * cs[:, k]) ** 2 + 2.0 * np.sum(edge * edge, axis=1)
    else:
        i = np.arange(n)
        r1 = 1.0 + cs[:, np.minimum(i, k)] + cs[:, np.minimum(n - 1 - i, k)]
        r1_sq = np.sum(r1 * r1, axis=1)
    qrq = one_r_one / n
    return n - qrq, tr_r2 - 2.0 * r1_sq / n + qrq * qrq


def moments_rows(rho: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """quadform.moments for each row of rho against the same basis q (p × n): R·q by FFT, batched."""
    import scipy.fft as sfft

    p, n = q.shape
    k = rho.shape[1] - 1
    r = rho[:, 1:]
    lags = np.arange(1, k + 1, dtype=np.float64)
    tr_r2 = n + 2.0 * np.sum((n - lags) * r * r, axis=1)
    nfft = sfft.next_fast_len(n + 2 * k, real=True)
    fq = sfft.rfft(q, nfft, axis=1)  # p × F
    tr1 = np.empty(rho.shape[0])
    tr2 = np.empty(rho.shape[0])
    per_chunk = max(1, (1 << 22) // (p * nfft))
    for r0 in range(0, rho.shape[0], per_chunk):
        rr = rho[r0 : r0 + per_chunk]
        kern = np.concatenate((rr[:, 1:][:, ::-1], rr), axis=1)  # m × (2k + 1)
        fk = sfft.rfft(kern, nfft, axis=1)
        rq = sfft.irfft(fk[:, None, :] * fq[None, :, :], nfft, axis=2)[:, :, k : k + n]  # m × p × n
        qrq = np.einsum("an,mbn->mab", q, rq)
        qr2q = np.einsum("man,man->m", rq, rq)
        tr1[r0 : r0 + rr.shape[0]] = n - np.einsum("maa->m", qrq)
        tr2[r0 : r0 + rr.shape[0]] = (
            tr_r2[r0 : r0 + rr.shape[0]] - 2.0 * qr2q + np.einsum("mab,mba->m", qrq, qrq)
        )
    return tr1, tr2


def estimates(reps: Replicas, basis: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D̃x_j, b̂_j, ν̂_j) of every replica by the run's own estimator: the mean (and the drift's
    columns, basis p × length) removed, ρ̂ by FFT, the cutoff, the mean's correction, the exact
    quadratic form."""
    import scipy.fft as sfft

    length = reps.length
    y = reps.y - reps.y.mean(axis=1, keepdims=True)  # float32: the estimator's noise is far larger
    if basis is not None:
        b32 = basis.astype(np.float32)
        y -= (y @ b32.T) @ b32
    dtilde = np.einsum("ij,ij->i", y, y, dtype=np.float64) / (length - 1)
    nfft = sfft.next_fast_len(2 * length - 1, real=True)
    rho = np.empty((y.shape[0], length), dtype=np.float32)
    per_chunk = max(1, (1 << 21) // nfft)
    for r0 in range(0, y.shape[0], per_chunk):
        f = sfft.rfft(y[r0 : r0 + per_chunk], nfft, axis=1)
        c = sfft.irfft(f.real**2 + f.imag**2, nfft, axis=1)[:, :length]
        c0 = c[:, :1]
        rho[r0 : r0 + c.shape[0]] = np.divide(c, c0, out=np.zeros_like(c), where=c0 > 0)
    lags = cutoffs(rho, length)
    tr1 = np.empty(y.shape[0])
    tr2 = np.empty(y.shape[0])
    # the cutoffs take a few dyadic values: each group's ρ̂ up to its own K, no work past it
    for k in np.unique(lags):
        rows = np.flatnonzero(lags == k)
        r = unbiased(rho[rows, : k + 1].astype(np.float64), lags[rows], length)
        t1, t2 = moments_mean_rows(r, length) if basis is None else moments_rows(r, basis)
        tr1[rows], tr2[rows] = t1, t2
    ok = (tr1 > 0) & (tr2 > 0)
    bias = np.where(ok, tr1 / (length - 1), np.nan)
    nu = np.where(ok, tr1 * tr1 / np.where(ok, tr2, 1.0), np.nan)
    return dtilde, bias, nu


def pivots(
    dtilde: np.ndarray,
    bias: np.ndarray,
    nu_hat: np.ndarray,
    variance: float,
    kappa: float,
    scale: float = 1.0,
) -> np.ndarray:
    """U_j(κ, s): the probability each replica would report that its true variance exceeds its own
    one, with ν' = ν̂_j²/(ν̂_j + κ) and D̃x_j/(s·b̂_j) for the variance."""
    nu = nu_hat * nu_hat / (nu_hat + kappa)
    return special.chdtr(nu, nu * dtilde / (scale * bias * variance))


def tail_shares(u: np.ndarray) -> np.ndarray:
    """(share U ≤ α, share U ≥ 1 − α) for each α of ALPHAS, as a 2 × len(ALPHAS) array."""
    a = np.asarray(ALPHAS)
    return np.stack((np.mean(u[:, None] <= a, axis=0), np.mean(u[:, None] >= 1.0 - a, axis=0)))


@dataclass(frozen=True)
class Calibration:
    kappa: float | None  # None: not calibratable
    nu_eff: float | None
    scale: float | None  # s: D̃x/(s·b̂) is the variance the figures use
    replicas: int
    shares_at_face_value: tuple[tuple[float, ...], tuple[float, ...]]  # κ = 0, s = 1
    shares: tuple[tuple[float, ...], tuple[float, ...]] | None  # at the (κ, s) chosen
    reason: str | None = None


#: The scales s tried for D̃x/(s·b̂): 1, and below it (a run whose ν̂ is high where D̃x is low has a
#: b̂ too close to 1 as well: its D̃x is lower than b̂ says).
SCALES: tuple[float, ...] = (1.0, 0.98, 0.96, 0.94, 0.92, 0.9, 0.87, 0.84, 0.8)


_LOG_NU = np.linspace(math.log(0.5), math.log(1e8), 400)
_QUANTILES: np.ndarray | None = None


def _quantile_table() -> np.ndarray:
    """χ²_{ν;q}/ν at q = α and 1 − α of ALPHAS (rows: lower α's, then upper), on a grid in log ν:
    the search below interpolates in it (to ~1e-5) rather than inverting χ² for every replica."""
    global _QUANTILES
    if _QUANTILES is None:
        nu = np.exp(_LOG_NU)
        rows = [special.chdtri(nu, 1.0 - a) / nu for a in ALPHAS]
        rows += [special.chdtri(nu, a) / nu for a in ALPHAS]
        _QUANTILES = np.array(rows)
    return _QUANTILES


def calibrate(nu_hat: float, reps: Replicas, basis: np.ndarray | None) -> Calibration:
    """(κ, s) of ν_eff = ν̂²/(ν̂ + κ) and D̃x/(s·b̂) from the bootstrap replicas (see the module's
    docstring): of the pairs (κ, s) for which no tail's share exceeds its α, the one whose shares are
    closest to the α's (sum of |share − α|): calibrated, and no more conservative than it must be.

    U_j ≤ α is Z_j ≤ s·χ²_{ν';α}/ν' with Z_j = D̃x_j/(b̂_j·D): the quantiles for each κ serve
    every s at once."""
    m = reps.y.shape[0]
    none: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())
    if not (math.isfinite(nu_hat) and nu_hat >= NU_MIN):
        return Calibration(
            None,
            None,
            None,
            m,
            none,
            None,
            f"ν̂ = {nu_hat:.3g} effective degrees of freedom, fewer than {NU_MIN:g}: too few independent "
            "stretches for the decision risk to be calibrated",
        )
    dt, b, nu = estimates(reps, basis)
    keep = np.isfinite(nu) & (nu > 0) & np.isfinite(b) & (b > 0)
    z = dt[keep] / (b[keep] * reps.variance)
    nu = nu[keep]
    table = _quantile_table()
    na = len(ALPHAS)
    alphas = np.asarray(ALPHAS)
    scales = np.asarray(SCALES)

    def shares(kappa: float) -> np.ndarray:
        """shares[s, side, α] for every scale s at this κ."""
        lnu = np.log(nu * nu / (nu + kappa))
        q = np.stack([np.interp(lnu, _LOG_NU, row) for row in table])  # 2·na × replicas
        lo = np.mean(z[None, None, :] <= scales[:, None, None] * q[None, :na, :], axis=2)
        hi = np.mean(z[None, None, :] >= scales[:, None, None] * q[None, na:, :], axis=2)
        return np.stack((lo, hi), axis=1)

    tup = lambda a: (tuple(float(v) for v in a[0]), tuple(float(v) for v in a[1]))  # noqa: E731
    face = shares(0.0)[0]
    k_max = nu_hat * nu_hat / NU_EFF_MIN - nu_hat  # ν_eff of the run down to NU_EFF_MIN at most
    kappas = np.concatenate(([0.0], np.geomspace(max(1e-3 * nu_hat, 0.05), k_max, 32)))
    best: tuple[float, float, float, np.ndarray] | None = None
    done = np.zeros(scales.size, dtype=bool)  # a larger κ at a scale already calibrated: only wider
    for kp in kappas:
        sh = shares(float(kp))
        for i in np.flatnonzero(~done):
            if np.all(sh[i] <= alphas[None, :]):
                done[i] = True
                cost = float(np.sum(np.abs(sh[i] - alphas[None, :])))
                if best is None or cost < best[0]:
                    best = (cost, float(kp), float(scales[i]), sh[i])
        if done.all():
            break
    if best is None:
        return Calibration(
            None,
            None,
            None,
            m,
            tup(face),
            None,
            f"ν̂ = {nu_hat:.3g}: no allowance for its error makes the bootstrap's tails as light as the "
            "figures would claim; too few independent stretches for the decision risk to be calibrated",
        )
    _, kp, sc, sh = best
    return Calibration(kp, nu_hat * nu_hat / (nu_hat + kp), sc, m, tup(face), tup(sh))
