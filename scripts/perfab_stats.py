"""Statistics of scripts/perf-ab: paired A/B comparison of two builds' speed.

Each repetition i times BASE and HEAD back to back (the order alternates), giving a pair of
rates (particle-steps/s). The comparison works on the paired log-ratios

    d_i = ln(HEAD_i / BASE_i)

which cancels what the two runs of one repetition share (machine load that drifts over seconds
to minutes, thermal state, the other tenants of a shared VM). The estimate of HEAD/BASE is the
geometric mean exp(mean d), and its confidence interval is the Student t-interval on the mean of
the d_i, exponentiated:

    exp(mean d  -/+  t_{(1+c)/2, n-1} * sd(d) / sqrt(n))

(a t-interval rather than a bootstrap because n is small, 5-20: the percentile bootstrap is too
narrow there, the t-interval is exact for normal d_i and robust enough otherwise).

Verdict, with threshold th (0.05 = 5 %) and the interval [lo, hi]:
  REGRESSION    hi < 1 - th: HEAD is slower by more than th at this confidence (exit 1)
  inconclusive  not a regression, but the estimate itself is below 1 - th: the interval is too
                wide to tell; rerun with more repetitions
  slower        hi < 1: HEAD is significantly slower, but not provably by more than th
  faster        lo > 1
  same          the interval contains 1: no difference beyond the noise
Only REGRESSION fails. Because the rule tests "slower by more than th" (not "slower"), a true
slowdown of at most th is flagged in at most (1-c)/2 of runs (2.5 % at c = 0.95); the price is
that a slowdown is caught reliably only when it exceeds th by about two half-widths of the
interval (see min_detectable()).

Python standard library + numpy only (no scipy: the t quantile is computed here).
"""

import functools
import math

import numpy as np

VERDICTS = ("REGRESSION", "inconclusive", "slower", "faster", "same")


def _betacf(a, b, x):
    """Continued fraction of the regularised incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-15:
            break
    return h


def betainc(a, b, x):
    """Regularised incomplete beta function I_x(a, b), 0 <= x <= 1."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def t_cdf(t, df):
    """Student t cumulative distribution function."""
    x = df / (df + t * t)
    tail = 0.5 * betainc(0.5 * df, 0.5, x)
    return 1.0 - tail if t > 0 else tail


@functools.lru_cache(maxsize=256)
def t_ppf(p, df):
    """Quantile of the Student t distribution (0 < p < 1), by bisection on t_cdf."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p = {p} outside (0, 1)")
    if df < 1:
        raise ValueError(f"df = {df} < 1")
    if p < 0.5:
        return -t_ppf(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def compare(base, head, threshold=0.05, confidence=0.95):
    """Paired comparison of per-repetition rates (higher is faster).

    base, head: sequences of equal length n >= 2, base[i] and head[i] timed in repetition i.
    Returns a dict: n, base_median, head_median, ratio (geometric mean of head/base), ci_lo,
    ci_hi, sd_log (sample sd of the log-ratios), half_width_log, verdict (see VERDICTS).
    """
    b = np.asarray(base, dtype=float)
    h = np.asarray(head, dtype=float)
    if b.shape != h.shape or b.ndim != 1:
        raise ValueError("base and head must be 1-D sequences of the same length")
    n = b.size
    if n < 2:
        raise ValueError("need at least 2 repetitions for a confidence interval")
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(h)) and np.all(b > 0) and np.all(h > 0)):
        raise ValueError("rates must be finite and positive")
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold {threshold} outside (0, 1)")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence {confidence} outside (0, 1)")
    d = np.log(h) - np.log(b)
    mean = float(d.mean())
    sd = float(d.std(ddof=1))
    hw = t_ppf(0.5 * (1.0 + confidence), n - 1) * sd / math.sqrt(n)
    ratio, lo, hi = math.exp(mean), math.exp(mean - hw), math.exp(mean + hw)
    limit = 1.0 - threshold
    if hi < limit:
        verdict = "REGRESSION"
    elif ratio < limit:
        verdict = "inconclusive"
    elif hi < 1.0:
        verdict = "slower"
    elif lo > 1.0:
        verdict = "faster"
    else:
        verdict = "same"
    return {
        "n": int(n),
        "base_median": float(np.median(b)),
        "head_median": float(np.median(h)),
        "ratio": ratio,
        "ci_lo": lo,
        "ci_hi": hi,
        "sd_log": sd,
        "half_width_log": hw,
        "verdict": verdict,
    }


def min_detectable(sd_log, n, threshold=0.05, confidence=0.95, power=0.8):
    """Smallest true slowdown (fraction, e.g. 0.12) flagged with probability ~power.

    Normal approximation for the spread of the estimate: flagged when
    mean d + t * sd/sqrt(n) < ln(1 - threshold).
    """
    se = sd_log / math.sqrt(n)
    t = t_ppf(0.5 * (1.0 + confidence), n - 1)
    z = 0.8416212335729143 if power == 0.8 else _norm_ppf(power)
    return 1.0 - math.exp(math.log(1.0 - threshold) - t * se - z * se)


def _norm_ppf(p):
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * math.erfc(-mid / math.sqrt(2.0)) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
