"""Classic retention baselines: van Genuchten (1980) per branch and a hysteresis scaling model.

Suction ``s >= 0`` in Pa (SI), degree of saturation ``Sr`` in [0, 1]. Everything is batched numpy with exact
derivatives; no per-point Python loop.

* :class:`VanGenuchten` -- van Genuchten (1980), thesis Eq. (1.4) form used for Figure 5.9::

      Sr(s) = S_res + (1 - S_res) [1 + (alpha s)^n]^(-m),   m = 1 - 1/n by default (Mualem constraint)

  (the thesis fits n = 7, m = 1.23, alpha = 0.27 1/kPa with m free, REFERENCE.md section 7).

* :class:`HysteresisScaling` -- the scaling model of Kool & Parker (1987, *Water Resour. Res.* 23(1), 105-114;
  Parker & Lenhard 1987, *Water Resour. Res.* 23(12), 2187-2196): a scanning curve is the main curve of its
  direction, scaled linearly in Sr so that it passes through the last reversal point (s_rev, Sr_rev) and keeps the
  end point of that main curve:

      wetting scan  (suction decreasing, ends at Sr = 1 at s = 0):
          Sr(s) = 1 - (1 - Sr_rev) (1 - Sr_w(s)) / (1 - Sr_w(s_rev))
      drying scan   (suction increasing, ends at S_res,d at s -> inf):
          Sr(s) = S_f + (Sr_rev - S_f) (Sr_d(s) - S_f) / (Sr_d(s_rev) - S_f),   S_f = min(S_res,d, S_res,w)

  The result is clamped to the main loop [Sr_w(s), Sr_d(s)] (a min/max of decreasing functions stays decreasing;
  the derivative is the one of the active piece). The model remembers one reversal per point, so scanning loops do
  not close exactly (the known "pumping" of first-order scaling models); the neural surrogate closes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rev2dike.errors import InputError, require

_TINY = 1e-12


def _arr(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise InputError(name, "non-finite values", "finite numbers")
    return a


@dataclass
class VanGenuchten:
    """van Genuchten (1980) retention curve. ``alpha`` in 1/Pa, ``n > 1``, ``m > 0`` (default 1 - 1/n)."""

    alpha: float
    n: float
    m: float | None = None
    S_res: float = 0.0

    def __post_init__(self):
        require(np.isfinite(self.alpha) and self.alpha > 0, "alpha", self.alpha, "a positive number [1/Pa]")
        require(np.isfinite(self.n) and self.n > 1, "n", self.n, "a number > 1")
        if self.m is None:
            self.m = 1.0 - 1.0 / self.n
        require(np.isfinite(self.m) and self.m > 0, "m", self.m, "a positive number")
        require(0 <= self.S_res < 1, "S_res", self.S_res, "a number in [0, 1)")
        self.alpha, self.n, self.m, self.S_res = float(self.alpha), float(self.n), float(self.m), float(self.S_res)

    # effective saturation Se = [1 + (alpha s)^n]^-m
    def _Se(self, s):
        with np.errstate(over="ignore"):
            x = np.power(self.alpha * np.maximum(s, 0.0), self.n)
            return np.power(1.0 + x, -self.m)

    def Sr(self, s):
        """Degree of saturation at suction ``s`` [Pa] (negative suction is treated as 0: saturated)."""
        s = _arr(s, "s")
        return self.S_res + (1.0 - self.S_res) * self._Se(s)

    def dSr_ds(self, s):
        """Exact dSr/ds [1/Pa] (<= 0): -(1 - S_res) m n alpha (alpha s)^(n-1) [1 + (alpha s)^n]^(-m-1)."""
        s = np.maximum(_arr(s, "s"), 0.0)
        a = self.alpha * s
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            d = -(1.0 - self.S_res) * self.m * self.n * self.alpha * np.power(a, self.n - 1.0) \
                * np.power(1.0 + np.power(a, self.n), -self.m - 1.0)
        return np.where(np.isfinite(d), d, 0.0)

    def Sr_and_dSr_ds(self, s):
        """(:meth:`Sr`, :meth:`dSr_ds`) from one pass: the same expressions (bit-identical results), sharing
        (alpha s)^n and the input check (what the seepage solver calls at quadrature points)."""
        s = np.maximum(_arr(s, "s"), 0.0)
        a = self.alpha * s
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            x = np.power(a, self.n)
            Sr = self.S_res + (1.0 - self.S_res) * np.power(1.0 + x, -self.m)
            d = -(1.0 - self.S_res) * self.m * self.n * self.alpha * np.power(a, self.n - 1.0) \
                * np.power(1.0 + x, -self.m - 1.0)
        return Sr, np.where(np.isfinite(d), d, 0.0)

    def suction(self, Sr):
        """Inverse: suction [Pa] at degree of saturation ``Sr`` in (S_res, 1]; inf at S_res."""
        Sr = _arr(Sr, "Sr")
        if np.any((Sr < self.S_res) | (Sr > 1.0)):
            raise InputError("Sr", f"values in [{Sr.min():.4g}, {Sr.max():.4g}]",
                             f"values in [S_res = {self.S_res:.4g}, 1]")
        Se = (Sr - self.S_res) / (1.0 - self.S_res)
        with np.errstate(divide="ignore"):
            return np.power(np.maximum(np.power(Se, -1.0 / self.m) - 1.0, 0.0), 1.0 / self.n) / self.alpha

    def dsuction_dSr(self, Sr):
        """Exact ds/dSr [Pa] of :meth:`suction` (= 1 / dSr_ds at s(Sr))."""
        s = self.suction(Sr)
        with np.errstate(divide="ignore"):
            return 1.0 / np.minimum(self.dSr_ds(s), -_TINY)

    def suction_and_dsuction_dSr(self, Sr):
        """(:meth:`suction`, :meth:`dsuction_dSr`) from one pass: the same expressions (bit-identical results), the
        inverse computed once (the baseline of the surrogate's full evaluation in ``bench surrogate-speed``)."""
        s = self.suction(Sr)
        with np.errstate(divide="ignore"):
            return s, 1.0 / np.minimum(self.dSr_ds(s), -_TINY)

    @classmethod
    def fit(cls, s, Sr, free_m: bool = True, fit_S_res: bool = True) -> "VanGenuchten":
        """Least-squares fit of Sr(s) on points (``s`` in Pa). ``free_m`` fits m independently of n (as the thesis
        does); ``fit_S_res`` fits the residual saturation in [0, min(Sr))."""
        from scipy.optimize import least_squares

        s, Sr = _arr(s, "s").ravel(), _arr(Sr, "Sr").ravel()
        require(s.size == Sr.size and s.size >= 4, "points", s.size, "at least 4 (s, Sr) pairs of equal length")
        require(bool(np.all((Sr >= 0) & (Sr <= 1))), "Sr", "values outside [0, 1]", "values in [0, 1]")
        pos = s > 0
        require(pos.sum() >= 3, "s", "fewer than 3 positive suctions", "at least 3 points with s > 0")
        # initial alpha: 1 / suction near Se = 0.5
        s0 = np.median(s[pos])
        smax = max(float(Sr.min()) - 1e-6, 0.0)

        la0 = float(np.log(1.0 / s0))

        def unpack(p):
            # bounded transforms: a flat or noisy branch can drive n -> 1 (exp(p1) underflows: n = 1.0 exactly, an
            # invalid van Genuchten) or alpha, m to overflow; clipping keeps every trial model valid and finite
            alpha = np.exp(np.clip(p[0], la0 - 25.0, la0 + 25.0)); n = 1.0 + np.exp(np.clip(p[1], -12.0, 6.0))
            m = np.exp(np.clip(p[2], -12.0, 6.0)) if free_m else 1.0 - 1.0 / n
            sres = smax / (1.0 + np.exp(-np.clip(p[3], -40.0, 40.0))) if fit_S_res else 0.0
            return alpha, n, m, sres

        def resid(p):
            alpha, n, m, sres = unpack(p)
            with np.errstate(over="ignore"):
                x = np.power(alpha * np.maximum(s, 0.0), n)
            return sres + (1 - sres) * np.power(1.0 + x, -m) - Sr

        best = None
        for n0 in (1.5, 3.0, 7.0):
            p0 = np.array([np.log(1.0 / s0), np.log(n0 - 1.0), np.log(1.0 - 1.0 / n0), -2.0])
            r = least_squares(resid, p0, method="lm" if s.size > 4 else "trf", max_nfev=4000)
            if best is None or r.cost < best.cost:
                best = r
        alpha, n, m, sres = unpack(best.x)
        return cls(alpha=float(alpha), n=float(n), m=float(m), S_res=float(sres))


@dataclass
class HysteresisState:
    """Hydraulic history of each point (numpy arrays of shape (N,)).

    ``direction``: +1 wetting (suction decreasing), -1 drying (suction increasing); ``s_rev`` [Pa], ``Sr_rev``: the
    last reversal point; ``s_last`` [Pa]: the suction of the last :meth:`HysteresisScaling.update` (NaN: none yet,
    the next update sets it without a reversal).
    """

    direction: np.ndarray
    s_rev: np.ndarray
    Sr_rev: np.ndarray
    s_last: np.ndarray | None = field(default=None)

    def __post_init__(self):
        self.direction = np.asarray(self.direction, dtype=np.int8)
        self.s_rev = np.asarray(self.s_rev, dtype=np.float64)
        self.Sr_rev = np.asarray(self.Sr_rev, dtype=np.float64)
        if self.s_last is None:
            self.s_last = np.full(self.s_rev.shape, np.nan)
        self.s_last = np.asarray(self.s_last, dtype=np.float64)
        shapes = {self.direction.shape, self.s_rev.shape, self.Sr_rev.shape, self.s_last.shape}
        require(len(shapes) == 1, "HysteresisState", f"shapes {sorted(shapes)}", "arrays of one shape")
        require(bool(np.all(np.isin(self.direction, (-1, 1)))), "direction", "values other than +1/-1",
                "+1 (wetting) or -1 (drying)")

    @classmethod
    def initial(cls, n: int, branch: str = "drying", s0: float | np.ndarray | None = None) -> "HysteresisState":
        """``n`` points on a main branch: ``"drying"`` starts saturated (reversal at s = 0, Sr = 1), ``"wetting"``
        starts dry (reversal at s = inf, Sr = 0). ``s0`` optionally sets ``s_last``."""
        require(branch in ("drying", "wetting"), "branch", branch, "'drying' or 'wetting'")
        require(int(n) >= 0, "n", n, "a non-negative integer")
        n = int(n)
        if branch == "drying":
            st = cls(np.full(n, -1), np.zeros(n), np.ones(n))
        else:
            st = cls(np.full(n, 1), np.full(n, np.inf), np.zeros(n))
        if s0 is not None:
            st.s_last = np.broadcast_to(np.asarray(s0, dtype=np.float64), (n,)).copy()
        return st

    def copy(self) -> "HysteresisState":
        return HysteresisState(self.direction.copy(), self.s_rev.copy(), self.Sr_rev.copy(), self.s_last.copy())

    def __len__(self) -> int:
        return int(self.s_rev.size)


@dataclass
class HysteresisScaling:
    """Kool & Parker (1987) scaling hysteresis model between a main drying and a main wetting van Genuchten curve."""

    drying: VanGenuchten
    wetting: VanGenuchten

    def _check(self, s, state):
        s = _arr(s, "s")
        require(s.shape == state.s_rev.shape or s.ndim == 0, "s", f"shape {s.shape}",
                f"shape {state.s_rev.shape} (one suction per state point)")
        return np.broadcast_to(s, state.s_rev.shape)

    def _pieces(self, s, state, main=None):
        """(value, derivative) of the scaled curve of each point's direction, before clamping (``main``: the main
        curves and derivatives at s, ((Sw, dSw), (Sd, dSd)), when already computed)."""
        d, w = self.drying, self.wetting
        (Sw_s, dSw_s), (Sd_s, dSd_s) = main if main is not None else (w.Sr_and_dSr_ds(s), d.Sr_and_dSr_ds(s))
        wet = state.direction > 0
        srev = state.s_rev
        # wetting scan
        Sw_rev = w.Sr(np.where(np.isfinite(srev), srev, 1e300))
        den_w = 1.0 - Sw_rev
        kw = np.where((den_w > _TINY) & np.isfinite(srev), (1.0 - state.Sr_rev) / np.maximum(den_w, _TINY), 1.0)
        val_w = 1.0 - kw * (1.0 - Sw_s)
        der_w = kw * dSw_s
        # drying scan
        Sd_rev = d.Sr(np.where(np.isfinite(srev), srev, 1e300))
        floor = min(d.S_res, w.S_res)  # <= every Sr_rev inside the loop, so the scaling factor is >= 0
        den_d = Sd_rev - floor
        kd = np.where(den_d > _TINY, np.maximum(state.Sr_rev - floor, 0.0) / np.maximum(den_d, _TINY), 1.0)
        val_d = floor + kd * (Sd_s - floor)
        der_d = kd * dSd_s
        return np.where(wet, val_w, val_d), np.where(wet, der_w, der_d)

    def _value_and_derivative(self, s, state):
        s = self._check(s, state)
        (lo, dlo), (hi, dhi) = main = (self.wetting.Sr_and_dSr_ds(s), self.drying.Sr_and_dSr_ds(s))
        v, dv = self._pieces(s, state, main)
        hi_eff = np.maximum(hi, lo)  # main curves may cross where the fits are poor: keep lo <= hi
        dhi_eff = np.where(hi >= lo, dhi, dlo)
        out = np.clip(v, lo, hi_eff)
        dout = np.where(v < lo, dlo, np.where(v > hi_eff, dhi_eff, dv))
        return out, dout

    def Sr(self, s, state: HysteresisState) -> np.ndarray:
        """Degree of saturation at suction ``s`` [Pa] on each point's current scanning curve."""
        return self._value_and_derivative(s, state)[0]

    def dSr_ds(self, s, state: HysteresisState) -> np.ndarray:
        """Exact dSr/ds [1/Pa] of :meth:`Sr` (the active piece of the clamp)."""
        return self._value_and_derivative(s, state)[1]

    def Sr_and_dSr_ds(self, s, state: HysteresisState) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`Sr`, :meth:`dSr_ds`) from one pass (each main curve and its derivative evaluated once)."""
        return self._value_and_derivative(s, state)

    def suction(self, Sr, state: HysteresisState) -> np.ndarray:
        """Inverse of :meth:`Sr` for each point's scanning curve (monotone bisection in log suction, batched)."""
        Sr = _arr(Sr, "Sr")
        require(bool(np.all((Sr >= 0) & (Sr <= 1))), "Sr", "values outside [0, 1]", "values in [0, 1]")
        Sr = np.broadcast_to(Sr, state.s_rev.shape)
        lo = np.full(Sr.shape, -6.0)   # log10 s [Pa]
        hi = np.full(Sr.shape, 9.0)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            too_wet = self.Sr(10.0 ** mid, state) > Sr  # Sr decreases with s: go higher
            lo = np.where(too_wet, mid, lo)
            hi = np.where(too_wet, hi, mid)
        s = 10.0 ** (0.5 * (lo + hi))
        return np.where(Sr >= self.Sr(np.zeros_like(s), state), 0.0, s)

    def update(self, s, state: HysteresisState, direction=None) -> HysteresisState:
        """New state after the (converged) suction ``s`` [Pa]: a reversal is recorded where the sign of the suction
        increment opposes the current direction (or, if given, where ``direction`` differs from it), at the
        previous suction and its saturation."""
        s = self._check(s, state).copy()
        new = state.copy()
        have = np.isfinite(state.s_last)
        ds = np.where(have, s - np.where(have, state.s_last, 0.0), 0.0)
        if direction is not None:
            nd = np.broadcast_to(np.asarray(direction), state.direction.shape)
            require(bool(np.all(np.isin(nd, (-1, 1)))), "direction", "values other than +1/-1",
                    "+1 (wetting) or -1 (drying)")
            ds = np.where(have & (nd != state.direction), -nd.astype(np.float64), 0.0)
        to_dry = (state.direction > 0) & (ds > 0)
        to_wet = (state.direction < 0) & (ds < 0)
        rev = to_dry | to_wet
        if np.any(rev):
            Sr_last = self.Sr(np.where(have, state.s_last, 0.0), state)
            new.s_rev = np.where(rev, state.s_last, state.s_rev)
            new.Sr_rev = np.where(rev, Sr_last, state.Sr_rev)
            new.direction = np.where(to_dry, -1, np.where(to_wet, 1, state.direction)).astype(np.int8)
        new.s_last = s
        return new

    @classmethod
    def fit(cls, s, Sr, direction, main=None, free_m: bool = True) -> "HysteresisScaling":
        """Fit the main drying curve on the points with ``direction == -1`` and the main wetting curve on
        ``direction == +1`` (restricted to ``main`` where given: a boolean mask of the points on main curves)."""
        s, Sr = _arr(s, "s").ravel(), _arr(Sr, "Sr").ravel()
        direction = np.asarray(direction).ravel()
        require(s.size == Sr.size == direction.size, "points", (s.size, Sr.size, direction.size), "equal lengths")
        m = np.ones(s.size, bool) if main is None else np.asarray(main, bool).ravel()
        dry, wet = m & (direction < 0), m & (direction > 0)
        require(dry.sum() >= 4 and wet.sum() >= 4, "direction", (int(dry.sum()), int(wet.sum())),
                "at least 4 drying and 4 wetting points")
        return cls(VanGenuchten.fit(s[dry], Sr[dry], free_m=free_m), VanGenuchten.fit(s[wet], Sr[wet], free_m=free_m))
