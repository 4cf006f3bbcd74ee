"""The clause result type and the confidence-interval helpers shared by clauses 5–10.

Every result of ISO 18646-2 clauses 5–10 is a :class:`Metric`: one number with its unit,
the number of trials behind it, a 95 % confidence interval and the version of the metric
definition that produced it. The interval helpers are pure and seeded, so the same data
always gives the same interval:

- :func:`clopper_pearson` — exact binomial interval for rates (detection, success);
- :func:`poisson_interval` — exact (Garwood) interval for event counts (contacts);
- :func:`t_interval` — Student-t interval for a mean (exact for normal samples);
- :func:`sd_interval` — chi-square interval for a standard deviation (exact for normal samples);
- :func:`bootstrap_interval` — seeded percentile bootstrap over trials (AT_p, RT_p);
- ``intervals.extreme_interval`` — maxima and minima over trials (normal quantile).

Every interval's coverage is measured by ``benchmarks/coverage.py``; the methods outside
93–97 % under their reference model are labelled approximate (``spec/metrics/coverage.py``).

scipy is imported inside the functions that need it (``isoplan validate`` must stay light).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from isoplan.spec.errors import MetricError
from isoplan.spec.metrics.coverage import approximate_note, measured_coverage
from isoplan.spec.metrics.intervals import extreme_interval
from isoplan.spec.metrics.names import FEW_TRIALS

CONFIDENCE = 0.95
"""Level of every interval isoplan reports."""
BOOTSTRAP_RESAMPLES = 2000
"""Resamples of the percentile bootstrap."""
BOOTSTRAP_SEED = 18646
"""Base seed of the bootstrap; each metric mixes in a CRC32 of its own key."""
BOOTSTRAP_MAX_N = 500
"""Above this many trials the bootstrap draws m = BOOTSTRAP_MAX_N out of n and rescales
the spread by sqrt(m / n) (m-out-of-n bootstrap, valid for smooth statistics)."""
BOOTSTRAP_BATCH = 4_000_000
"""Numbers resampled at once; larger problems are processed in batches of resamples."""
ANGLE_CEILING = 180.0
"""deg: the largest absolute angle (angles are recast into (-180, 180])."""

Better = Literal["lower", "higher"] | None
Interval = tuple[float | None, float | None]


@dataclass(frozen=True)
class Metric:
    """One clause result (ISO 18646-2 clauses 5–10) of one test configuration.

    ``samples`` are the per-trial values behind ``value`` (what each metric uses is listed in
    docs/metrics.md); ``runner diff`` runs its significance tests on them. ``warning`` is a
    human-readable note (e.g. fewer than 10 trials, an approximate interval) carried into
    the report. ``ci_coverage`` is the measured coverage of an approximate interval (None
    for an interval validated as 95 %).
    """

    clause: str
    configuration: str
    name: str
    value: float
    unit: str
    n: int
    ci_low: float | None
    ci_high: float | None
    version: str
    better: Better = None
    samples: tuple[float, ...] = ()
    warning: str | None = None

    @property
    def ci_coverage(self) -> float | None:
        """Measured coverage (0..1) of this result's interval method when it is approximate
        (outside 93–97 % under its reference model), else None."""
        if self.ci_low is None and self.ci_high is None:
            return None
        return measured_coverage(self.clause, self.name, self.n)

    def to_json(self) -> dict[str, Any]:
        """The stored form: ``{clause, configuration, metric, value, unit, n, ci_low, ci_high,
        ci_coverage, version}``."""
        return {
            "clause": self.clause,
            "configuration": self.configuration,
            "metric": self.name,
            "value": _finite_or_none(self.value),
            "unit": self.unit,
            "n": int(self.n),
            "ci_low": _finite_or_none(self.ci_low),
            "ci_high": _finite_or_none(self.ci_high),
            "ci_coverage": self.ci_coverage,
            "version": self.version,
        }


def _finite_or_none(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def few_trials_warning(n: int) -> str | None:
    """The report note for fewer than :data:`FEW_TRIALS` trials, else None."""
    if n < FEW_TRIALS:
        return f"only {n} trial(s); at least {FEW_TRIALS} are needed for a conforming result"
    return None


def metric(
    *,
    clause: str,
    configuration: str,
    name: str,
    value: float,
    unit: str,
    samples: tuple[float, ...] | Sequence[float] | np.ndarray,
    interval: Interval,
    version: str,
    better: Better,
    n: int | None = None,
) -> Metric:
    """Build a :class:`Metric`; ``n`` defaults to the number of samples."""
    if isinstance(samples, tuple):  # already converted (shared between metrics)
        values = samples
    else:
        values = tuple(np.asarray(samples, dtype=float).ravel().tolist())
    count = int(len(values) if n is None else n)
    lo, hi = interval
    notes = [few_trials_warning(count)]
    if lo is not None or hi is not None:
        notes.append(approximate_note(clause, name, count))
    return Metric(
        clause=clause,
        configuration=configuration,
        name=name,
        value=float(value),
        unit=unit,
        n=count,
        ci_low=None if lo is None else float(lo),
        ci_high=None if hi is None else float(hi),
        version=version,
        better=better,
        samples=values,
        warning="; ".join(x for x in notes if x) or None,
    )


# -- exact intervals -------------------------------------------------------------------------


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Clopper–Pearson) interval of a binomial rate k / n.

    ``[B(a/2; k, n-k+1), B(1-a/2; k+1, n-k)]`` with B the beta quantile, a = 1 - confidence;
    the lower bound is 0 for k = 0 and the upper bound 1 for k = n.
    """
    if n <= 0:
        raise MetricError("a rate needs at least one trial (n = 0)")
    if not 0 <= k <= n:
        raise MetricError(f"successes k = {k} must lie in 0..n = {n}")
    from scipy.stats import beta

    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def poisson_interval(k: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Garwood) interval of a Poisson count k: chi-square quantiles / 2."""
    if k < 0:
        raise MetricError(f"a count must be >= 0, got {k}")
    from scipy.stats import chi2

    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(chi2.ppf(a / 2, 2 * k) / 2)
    hi = float(chi2.ppf(1 - a / 2, 2 * k + 2) / 2)
    return lo, hi


def t_interval(samples: np.ndarray, confidence: float = CONFIDENCE) -> Interval:
    """Student-t interval of the mean, ``x̄ ± t(1-a/2, n-1) s / sqrt(n)``; (None, None) for n < 2."""
    x = np.asarray(samples, dtype=float).ravel()
    n = x.size
    if n < 2:
        return None, None
    from scipy.stats import t

    mean = float(x.mean())
    half = float(t.ppf(0.5 + confidence / 2, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    return mean - half, mean + half


def sd_interval(sd: float, n: int, confidence: float = CONFIDENCE) -> Interval:
    """Chi-square interval of a sample standard deviation with n - 1 degrees of freedom."""
    if n < 2 or not math.isfinite(sd):
        return None, None
    from scipy.stats import chi2

    a = 1.0 - confidence
    df = n - 1
    return sd * math.sqrt(df / chi2.ppf(1 - a / 2, df)), sd * math.sqrt(df / chi2.ppf(a / 2, df))


# -- bootstrap -------------------------------------------------------------------------------


def seed_for(key: str) -> int:
    """The bootstrap seed of one metric: :data:`BOOTSTRAP_SEED` mixed with CRC32(key)."""
    return BOOTSTRAP_SEED ^ zlib.crc32(key.encode("utf-8"))


def bootstrap_interval(
    data: np.ndarray,
    statistic: Callable[[np.ndarray], np.ndarray],
    key: str,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = CONFIDENCE,
    estimate: float | None = None,
) -> Interval:
    """Seeded percentile bootstrap interval over the trials (rows) of ``data``.

    ``statistic`` maps a batch of resamples, shape ``(B, m, *data.shape[1:])``, to ``(B,)``.
    It is called once (vectorised). With n > :data:`BOOTSTRAP_MAX_N` an m-out-of-n bootstrap
    is drawn and the percentile offsets from the full-sample estimate (``estimate``, computed
    with ``statistic`` when not given) are scaled by sqrt(m / n). (None, None) for fewer
    than 2 trials.
    """
    x = np.asarray(data, dtype=float)
    n = x.shape[0]
    if n < 2:
        return None, None
    rng = np.random.default_rng(seed_for(key))
    m = min(n, BOOTSTRAP_MAX_N)
    idx = rng.integers(0, n, size=(resamples, m))
    per_resample = m * max(1, x[0].size)
    step = max(1, BOOTSTRAP_BATCH // per_resample)  # bound the temporaries, same result
    stats = np.concatenate([
        np.asarray(statistic(np.take(x, idx[lo : lo + step], axis=0)), dtype=float).ravel()
        for lo in range(0, resamples, step)
    ])  # fmt: skip
    a = 1.0 - confidence
    q_lo, q_hi = np.quantile(stats, [a / 2, 1 - a / 2])
    if m == n:
        return float(q_lo), float(q_hi)
    full = estimate if estimate is not None else float(np.asarray(statistic(x[None]))[0])
    scale = math.sqrt(m / n)
    return full + scale * (float(q_lo) - full), full + scale * (float(q_hi) - full)


# -- per-trial aggregates --------------------------------------------------------------------

Aggregate = Literal["mean", "max", "min", "std", "sum"]


def aggregate_metric(
    values: Sequence[float] | np.ndarray,
    how: Aggregate,
    *,
    clause: str,
    configuration: str,
    name: str,
    unit: str,
    version: str,
    better: Better,
    floor: float = 0.0,
    ceiling: float | None = None,
) -> Metric | None:
    """A metric over per-trial values (NaN values are dropped), or None if none are left.

    Intervals: ``mean`` t-interval; ``std`` chi-square (None for n < 2); ``max`` / ``min``
    the normal-quantile interval of the median of the maximum / minimum of n trials
    (``intervals.extreme_interval``; it can lie above the observed maximum); ``sum`` of
    counts: exact Poisson interval. Mean and extreme intervals are kept within
    [``floor``, ``ceiling``], the range of the quantity: every result of clauses 6–10 is
    non-negative (distances, times, absolute angles; the path-length ratio is >= 1), and
    absolute angles (unit deg) are at most 180° unless ``ceiling`` says otherwise.
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0 or (how == "std" and x.size < 2):
        return None
    if ceiling is None and unit == "deg":
        ceiling = ANGLE_CEILING
    interval: Interval
    if how in ("mean", "max", "min"):
        value = float(x.mean() if how == "mean" else x.max() if how == "max" else x.min())
        lo, hi = t_interval(x) if how == "mean" else extreme_interval(x, how)
        interval = _within(lo, hi, floor, ceiling)
    elif how == "std":
        value = float(x.std(ddof=1))
        interval = sd_interval(value, x.size)
    elif how == "sum":
        value = float(x.sum())
        interval = poisson_interval(round(value))
    else:  # pragma: no cover - Literal guards this
        raise MetricError(f"unknown aggregate {how!r}")
    return metric(
        clause=clause,
        configuration=configuration,
        name=name,
        value=value,
        unit=unit,
        samples=x,
        interval=interval,
        version=version,
        better=better,
    )


def _within(lo: Any, hi: Any, floor: float, ceiling: float | None) -> Interval:
    """(lo, hi) clipped into [floor, ceiling]; (None, None) stays."""
    if lo is None or hi is None:
        return None, None
    top = math.inf if ceiling is None else ceiling
    return float(min(max(lo, floor), top)), float(min(max(hi, floor), top))


def rate_metric(
    outcomes: Sequence[bool] | np.ndarray,
    *,
    clause: str,
    configuration: str,
    name: str,
    version: str,
    better: Better = "higher",
) -> Metric:
    """A rate in 0..1 over trials with its Clopper–Pearson interval; samples are 0/1."""
    x = np.asarray(outcomes, dtype=bool).ravel()
    if x.size == 0:
        raise MetricError(f"{clause}/{configuration}: {name} needs at least one trial")
    k = int(x.sum())
    return metric(
        clause=clause,
        configuration=configuration,
        name=name,
        value=k / x.size,
        unit="1",
        samples=x.astype(float),
        interval=clopper_pearson(k, x.size),
        version=version,
        better=better,
    )


def recast_deg(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles (deg) into (-180, +180] (ISO 18646-2 5.2: the recast of o_j - o_c)."""
    a = np.asarray(angle, dtype=float)
    r = np.asarray(a - 360.0 * np.rint(a / 360.0))  # [-180, 180], a whole number of turns off
    if r.ndim == 0:
        return np.asarray(r + 360.0 if r <= -180.0 else r - 360.0 if r > 180.0 else r)
    r[r <= -180.0] += 360.0
    r[r > 180.0] -= 360.0
    return r


def keep(metrics: Sequence[Metric | None]) -> list[Metric]:
    """Drop the metrics that are undefined for the data (None)."""
    return [m for m in metrics if m is not None]
