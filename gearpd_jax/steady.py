"""Steady state: is a series of dissipation per cycle stationary?

A damper bed starts from a loose random packing; its collapse dissipates 100–1 000 times what the
settled bed dissipates per mesh cycle. A dissipation figure therefore counts only when its window
is stationary. The test (:func:`stationarity`) takes the energy dissipated in each of ``n``
consecutive excitation cycles, ``x_1 … x_n`` (J), and accepts the series when both hold:

1. **the halves agree**: ``|m₂ − m₁| ≤ z·√2·s₂``, with ``m_k`` the mean of the first and the
   second half and ``s₂ = sd₂/√n₂`` the second half's standard error (the later half is the
   candidate steady state; its scatter is the scale for both, so that a transient's own spread
   in the first half cannot widen the band it is judged by);
2. **no trend**: the least-squares slope ``b`` against the cycle index satisfies
   ``|b| ≤ z·se(b)``.

Both are taken on ``ln(x + 10⁻³ x̄)`` (a settling transient decays multiplicatively, and on the
linear scale its own first large values inflate the s.e. that is meant to judge it; the offset
gives a cycle of zero dissipation, a bed in free fall, a logarithm), and on ``x`` itself when the mean is not positive.

``z = 2`` (about 95 % of stationary, uncorrelated series pass each test; a positively correlated
series is rejected more often, which errs on the side of settling longer). Differences below
``rtol`` (10 %) of the mean (``ln(1 + rtol)`` on the log scale) pass either test whatever their
scatter. Why a floor: in the full
frame gravity turns with the gear, so a settled bed's dissipation per mesh cycle is periodic with
the revolution (24 mesh cycles), not constant — measured ±8 % on a 4 mm bed with the
``xiao2016`` gear preset and ±20–30 % with ``physical`` at 600 rpm, while without gravity the same
bed holds its level to ±2 %. A window of at least one revolution has the swing's first harmonic
fitted and removed before the tests (``period``). A shorter window sees part of the swing as a
smooth trend with almost no scatter, which no standard error covers; the settling transient it must
reject is 100–1 000 times the steady level. The floor therefore bounds what a "steady" window can
still hold of either: a drift of at most 10 % of the mean across the window. Averaging over the
revolution (a window of whole revolutions, or the gear's 8 holes at their angles) removes the
gravity swing from a figure. At least :data:`MIN_CYCLES` cycles are needed; a shorter window is
*untested* (``steady`` is ``None``), never called steady.

The cycle is the excitation's period (:func:`cycle_time`): the mesh period 60/(24·rpm) s for the
gear excitation and a constant speed, the shaker's period for the shaker. :func:`per_cycle_series`
turns the per-block cumulative dissipation that a run records into the per-cycle series.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: Fewest cycles a window must hold to be tested (two halves of two cycles).
MIN_CYCLES = 4
#: Acceptance level of both tests, in standard errors.
Z = 2.0
#: Relative differences below this fraction of the mean always pass (see the module docstring).
RTOL = 0.1
#: Offset of the log scale, as a fraction of the window's mean (so that zeros have a logarithm).
LOG_OFFSET = 1e-3
#: Cycle used when the excitation has no period (no speed, no shaker), s.
DEFAULT_CYCLE = 1e-3


def cycle_time(rpm: float, excitation: str = "gear", sine_freq: float = 0.0) -> float:
    """The excitation's period, s: the shaker's ``1/sine_freq`` for ``excitation="sine"``, else
    the mesh period ``60/(24 rpm)``; :data:`DEFAULT_CYCLE` when neither is defined."""
    if excitation == "sine" and sine_freq > 0:
        return 1.0 / float(sine_freq)
    from gearpd_jax.gear.paper import mesh_period  # noqa: PLC0415

    return mesh_period(rpm) or DEFAULT_CYCLE


@dataclasses.dataclass(frozen=True)
class Stationarity:
    """Outcome of :func:`stationarity` on a series of ``n`` cycles (energies in J per cycle).

    ``steady`` is True/False, or None when ``n < MIN_CYCLES`` (not tested); ``halves`` are the
    two halves' (mean, standard error); ``slope`` and ``slope_se`` are per cycle (J per cycle per
    cycle); ``reason`` says which test failed."""

    steady: bool | None
    n: int
    mean: float
    stderr: float
    halves: tuple
    slope: float
    slope_se: float
    reason: str

    def to_dict(self) -> dict:
        return {"steady": self.steady, "cycles": self.n, "mean_J": self.mean,
                "stderr_J": self.stderr, "first_half_J": list(self.halves[0]),
                "second_half_J": list(self.halves[1]), "slope_J_per_cycle": self.slope,
                "slope_se_J_per_cycle": self.slope_se, "reason": self.reason}


def _mean_se(x: np.ndarray) -> tuple[float, float]:
    m = float(np.mean(x))
    se = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.inf
    return m, se


def stationarity(x, z: float = Z, rtol: float = RTOL, period: float | None = None,
                 unit: str = "J") -> Stationarity:
    """Test a per-cycle series ``x`` (1-D, ``unit`` per cycle: J for a dissipation) for
    stationarity (module docstring).

    ``period``: the length in cycles of a known periodic swing (gravity's revolution, see
    :func:`revolution_cycles`). When the window holds at least one period, the swing's first
    harmonic is fitted together with the level and the trend and removed before both tests, so
    that a window of whole revolutions is judged on its drift, not on gravity's phase."""
    x = np.asarray(x, float).ravel()
    if z <= 0:
        raise ValueError(f"z: expected a positive number of standard errors, got {z!r}")
    if rtol < 0:
        raise ValueError(f"rtol: expected a non-negative fraction, got {rtol!r}")
    n = len(x)
    nan = (math.nan, math.nan)
    if n == 0:
        return Stationarity(None, 0, math.nan, math.nan, (nan, nan), math.nan, math.nan,
                            "empty window")
    if not np.all(np.isfinite(x)):
        return Stationarity(False, n, math.nan, math.nan, (nan, nan), math.nan, math.nan,
                            "non-finite values")
    mean, se = _mean_se(x)
    if n < MIN_CYCLES:
        return Stationarity(None, n, mean, se, (nan, nan), math.nan, math.nan,
                            f"window of {n} cycle(s) is too short to test (needs {MIN_CYCLES})")
    h = n // 2
    first, second = _mean_se(x[:h]), _mean_se(x[n - h:])
    k = np.arange(n, dtype=float) - 0.5 * (n - 1)
    b, b_se = _slope(k, x)
    # The decision is taken on ln x: a decay is multiplicative, and on the linear scale the
    # first large values of a transient inflate its own s.e.
    if mean > 0:  # zeros (a bed at rest, free fall) and round-off negatives: offset, clipped
        y, floor = np.log(np.maximum(x, 0.0) + LOG_OFFSET * mean), math.log1p(rtol)
    else:
        y, floor = x, rtol * abs(mean)
    if period is not None and period > 0 and n >= period and n >= 6:
        ph = 2 * np.pi * np.arange(n) / float(period)
        a = np.stack([np.ones(n), k, np.cos(ph), np.sin(ph)], 1)
        coef = np.linalg.lstsq(a, y, rcond=None)[0]
        y = y - a[:, 2:] @ coef[2:]
    y1, y2 = _mean_se(y[:h]), _mean_se(y[n - h:])
    # The second half is the candidate steady state: its scatter sets the scale for both halves
    # (a transient's own spread in the first half must not widen the band it is judged by).
    halves_ok = abs(y2[0] - y1[0]) <= max(z * y2[1] * math.sqrt(2.0), floor)
    by, by_se = _slope(k, y)
    # the trend's change across the window against the same floor as the halves' difference
    trend_ok = abs(by) <= max(z * by_se, floor / (n - 1))
    if halves_ok and trend_ok:
        reason = "halves agree, no trend"
    elif not halves_ok:
        reason = (f"halves differ: {first[0]:.3g} vs {second[0]:.3g} {unit} per cycle "
                  f"(more than {z:g}·√2 s.e. of the second half and {100 * rtol:g} %)")
    else:
        reason = (f"trend: {b:.3g} {unit} per cycle per cycle (more than {z:g} s.e. and "
                  f"{100 * rtol:g} % across the window)")
    return Stationarity(bool(halves_ok and trend_ok), n, mean, se, (first, second), b, b_se,
                        reason)


def _slope(k: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of ``y`` on centred ``k`` and its standard error."""
    kk = float(np.dot(k, k))
    b = float(np.dot(k, y - y.mean()) / kk)
    resid = y - y.mean() - b * k
    return b, float(math.sqrt(np.dot(resid, resid) / (len(y) - 2) / kk))


def revolution_cycles(rpm: float, cycle: float, frame: str = "full",
                      gravity: float = 9.81) -> float | None:
    """Cycles per gear revolution when gravity turns in the gear's frame (``frame="full"``,
    non-zero gravity, ``rpm > 0``), else None: the period of the gravity swing that
    :func:`stationarity` removes from windows of at least one revolution."""
    if frame != "full" or gravity == 0 or rpm <= 0:
        return None
    return 60.0 / float(rpm) / float(cycle)


def per_cycle_series(t, cumulative, t0: float, cycle: float, e0: float = 0.0) -> np.ndarray:
    """Energy dissipated in each whole cycle ``[t0 + k·cycle, t0 + (k+1)·cycle)`` covered by the
    samples, J.

    Args:
        t: sample times (increasing), s; ``cumulative``: the cumulative dissipation at those
            times, J (the ledger's running total).
        t0: start of the first cycle, s; ``e0``: the cumulative value at ``t0`` (the sample
            before the first one; 0 when the ledger was reset at ``t0``).
        cycle: the cycle length, s.
    The cumulative curve is interpolated linearly between samples (blocks are much shorter than a
    cycle)."""
    t = np.concatenate([[float(t0)], np.asarray(t, float).ravel()])
    c = np.concatenate([[float(e0)], np.asarray(cumulative, float).ravel()])
    if cycle <= 0:
        raise ValueError(f"cycle: expected a positive time in s, got {cycle!r}")
    n = math.floor((t[-1] - t0) / cycle * (1 + 1e-9))
    if n < 1:
        return np.zeros(0)
    edges = t0 + cycle * np.arange(n + 1)
    return np.diff(np.interp(edges, t, c))
