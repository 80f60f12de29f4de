"""Residual vectors (measured - predicted), noise floors and metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK_S = 10            # power/voltage residuals are averaged over 10 s blocks
SOC_EVERY_S = 30        # SOC residual sampled every 30 s
FLOOR = {"battery_power_w": 300.0, "battery_voltage_v": 0.5, "soc": 0.005}  # noise floors (W, V, -)
# The voltage residual of the current cell tables carries a slow OCV offset of ~10-20 V that no library
# effect describes. The selection uses it HIGH-PASSED: the 10 s block voltage residual minus its centred
# moving mean over VOLTAGE_HP_BLOCKS blocks, which keeps the fast sag ~ current (battery_resistance) and
# drops the slow offset.
USE_VOLTAGE = True
VOLTAGE_HP_BLOCKS = 31


def block_mean(x: np.ndarray, n: int = BLOCK_S) -> np.ndarray:
    m = x.size // n
    return x[: m * n].reshape(m, n).mean(axis=1) if m else np.zeros(0)


def rice_sigma(x: np.ndarray) -> float:
    """Noise standard deviation from first differences, insensitive to slow structure."""
    return float(np.sqrt(np.mean(np.diff(x) ** 2) / 2.0)) if x.size > 2 else 0.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Scales:
    """Noise scales used to normalise each residual channel (W, V, -) and per-channel weights
    w = sqrt((1 - rho) / (1 + rho)) for the lag-1 autocorrelation rho of the starting residual: a
    weighted residual of n samples carries about n w^2 independent values (AR(1)), so the channels enter
    the fit by their information, not their sample count (the 30 s SOC samples of a slow drift count
    little)."""

    power_w: float
    voltage_v: float
    soc: float
    w_power: float = 1.0
    w_voltage: float = 1.0
    w_soc: float = 1.0
    phases: bool = False   # power rows split by driving phase (parts)

    def to_dict(self) -> dict:
        return {"power_w": self.power_w, "voltage_v": self.voltage_v, "soc": self.soc,
                "w_power": self.w_power, "w_voltage": self.w_voltage, "w_soc": self.w_soc, "phases": self.phases}


def high_pass(x: np.ndarray, n: int = VOLTAGE_HP_BLOCKS) -> np.ndarray:
    """x minus its centred moving mean over n points (window shrinking at the ends)."""
    from ev_gym.grade import _centred_mean

    return x - _centred_mean(x, n // 2) if x.size else x


def parts(rep, phases: bool = False) -> dict:
    """Residual pieces of one replay: power block means, high-passed voltage block means, SOC samples.

    phases: the power rows split by driving phase (`replay.PHASES`: cruise, acceleration, braking): per
    10 s block, the sum of the residual over the block's steps in each phase / the block length, so the
    three rows of a block add up to its mean. Inertia shows as + in acceleration and - in braking (more
    regen), a drivetrain efficiency as + in both: the split is what tells a heavier car from a less
    efficient one inside a block that starts and ends at the same speed."""
    res_p = rep.residual("battery_power_w")
    if phases:
        p = np.concatenate([block_mean(np.where(rep.phase == c, res_p, 0.0)) for c in range(3)])
    else:
        p = block_mean(res_p)
    return {"p": p, "v": high_pass(block_mean(rep.residual("battery_voltage_v"))),
            "s": rep.residual("soc")[SOC_EVERY_S - 1 :: SOC_EVERY_S]}


def _weight(xs) -> float:
    """AR(1) weight from the lag-1 autocorrelation of the HIGH-PASSED residual: the slow structure the
    effects are to explain (offsets, drifts) must not count as correlated noise."""
    rho = min(max(lag1([high_pass(x) for x in xs]), 0.0), 0.98)
    return float(np.sqrt((1.0 - rho) / (1.0 + rho)))


def estimate_scales(reps, *, phases: bool = False) -> Scales:
    """Pooled Rice noise estimate per channel, not below FLOOR, and AR(1) weights (see Scales)."""
    ps = [parts(r, phases) for r in reps]
    sp = np.sqrt(np.mean([rice_sigma(p["p"]) ** 2 for p in ps]))
    sv = np.sqrt(np.mean([rice_sigma(p["v"]) ** 2 for p in ps]))
    ss = np.sqrt(np.mean([rice_sigma(p["s"]) ** 2 for p in ps]))
    return Scales(power_w=max(sp, FLOOR["battery_power_w"]), voltage_v=max(sv, FLOOR["battery_voltage_v"]),
                  soc=max(ss, FLOOR["soc"]), w_power=_weight([p["p"] for p in ps]),
                  w_voltage=_weight([p["v"] for p in ps]), w_soc=_weight([p["s"] for p in ps]), phases=phases)


def noise_n(reps, scales: Scales) -> float:
    """Expected weighted SSE of noise alone, = the effective number of residuals: sum n_i w_i^2."""
    total = 0.0
    for r in reps:
        p = parts(r, scales.phases)
        total += p["p"].size * scales.w_power**2 + p["s"].size * scales.w_soc**2
        if USE_VOLTAGE:
            total += p["v"].size * scales.w_voltage**2
    return total


def segments(reps, scales: Scales) -> list[np.ndarray]:
    """Normalised residual segments (per trip and channel), the pieces `vector` stacks."""
    out = []
    for r in reps:
        p = parts(r, scales.phases)
        out += [p["p"] * (scales.w_power / scales.power_w), p["s"] * (scales.w_soc / scales.soc)]
        if USE_VOLTAGE:
            out.append(p["v"] * (scales.w_voltage / scales.voltage_v))
    return out


def block_ids(reps, block_s: float, phases: bool = False) -> np.ndarray:
    """Per row of `vector(reps, ...)`: the index of the time block (`block_s` long, counted over all trips in
    order) the row falls in; power, voltage and SOC rows of the same stretch of road share a block."""
    out, offset = [], 0
    for r in reps:
        p = parts(r, phases)
        dt = float(r.time_s[1] - r.time_s[0]) if r.time_s.size > 1 else 1.0
        n_p = p["p"].size // 3 if phases else p["p"].size
        t_p = np.tile(np.arange(n_p) * BLOCK_S * dt, 3 if phases else 1)
        t_s = (np.arange(p["s"].size) + 1) * SOC_EVERY_S * dt - dt
        ids = [t_p, t_s, t_p[: p["v"].size]] if USE_VOLTAGE else [t_p, t_s]   # v has n_p rows
        ids = [offset + (t // block_s).astype(int) for t in ids]
        out += ids
        offset = max(int(i.max()) for i in ids if i.size) + 1 if any(i.size for i in ids) else offset
    return np.concatenate(out) if out else np.zeros(0, int)


def vector(reps, scales: Scales) -> np.ndarray:
    """Stacked normalised residual of several replays."""
    return np.concatenate(segments(reps, scales))


def lag1(segs) -> float:
    """Pooled lag-1 autocorrelation of residual segments (pairs within a segment only)."""
    num = den = 0.0
    for x in segs:
        if x.size > 2:
            num += float(x[:-1] @ x[1:])
            den += float(x @ x)
    return num / den if den > 0 else 0.0


def effective_n(segs) -> float:
    """Effective number of independent residuals under an AR(1) model, summed over segments:
    n_i (1 - rho_i) / (1 + rho_i), rho_i the lag-1 autocorrelation clipped to [0, 0.98], >= 1 each."""
    total = 0.0
    for x in segs:
        rho = min(max(lag1([x]), 0.0), 0.98)
        total += max(x.size * (1.0 - rho) / (1.0 + rho), 1.0)
    return total


def pooled_rmse_w(rmse_w, steps) -> float:
    """RMSE (W) pooled from per-trip RMSEs `rmse_w` (W) of trips with `steps` samples each."""
    rmse, n = np.asarray(rmse_w, float), np.asarray(steps, float)
    return float(np.sqrt(np.sum(rmse**2 * n) / np.sum(n)))


def metrics(reps) -> dict:
    """energy_error_frac (pooled, signed, (pred - meas)/meas), per-trip values and their mean |.|,
    power_rmse_w (1 Hz battery power), soc_mae_pct, voltage_rmse_v, battery_temp_rmse_k."""
    if not reps:
        return {}
    e_meas = np.array([np.sum(r.meas["battery_power_w"]) for r in reps])
    e_pred = np.array([np.sum(r.pred["battery_power_w"]) for r in reps])
    per = (e_pred - e_meas) / e_meas
    res_p = np.concatenate([r.residual("battery_power_w") for r in reps])
    res_s = np.concatenate([r.residual("soc") for r in reps])
    res_v = np.concatenate([r.residual("battery_voltage_v") for r in reps])
    tb = [r.residual("battery_temp_c") for r in reps if r.meas["battery_temp_c"] is not None]
    return {"energy_error_frac": float((e_pred.sum() - e_meas.sum()) / e_meas.sum()),
            "energy_error_abs_mean_frac": float(np.mean(np.abs(per))),
            "energy_error_frac_per_trip": {r.trip_name: float(x) for r, x in zip(reps, per, strict=True)},
            "power_rmse_w": float(np.sqrt(np.mean(res_p**2))),
            "soc_mae_pct": float(100 * np.mean(np.abs(res_s))),
            "voltage_rmse_v": float(np.sqrt(np.mean(res_v**2))),
            "battery_temp_rmse_k": float(np.sqrt(np.mean(np.concatenate(tb) ** 2))) if tb else None,
            "n_trips": len(reps)}


def structure(reps, trips) -> dict:
    """Correlation of the 10 s power residual with candidate drivers, pooled over trips."""
    feats: dict[str, list] = {k: [] for k in ("speed_mps", "accel_abs_mps2", "grade_rad", "ambient_temp_c",
                                               "battery_temp_c", "time_since_start_s", "regen_share")}
    res = []
    for r, t in zip(reps, trips, strict=True):
        res.append(block_mean(r.residual("battery_power_w")))
        v = t.speed_mps[1:]
        feats["speed_mps"].append(block_mean(v))
        feats["accel_abs_mps2"].append(block_mean(np.abs(np.diff(t.speed_mps)) / t.dt_s))
        feats["grade_rad"].append(block_mean(t.grade_rad[1:]))
        feats["ambient_temp_c"].append(block_mean(t.ambient_temp_c[1:]))
        tb = t.battery_temp_c if t.battery_temp_c is not None else t.ambient_temp_c
        feats["battery_temp_c"].append(block_mean(tb[1:]))
        feats["time_since_start_s"].append(block_mean(r.time_s))
        feats["regen_share"].append(block_mean((r.meas["battery_power_w"] < 0).astype(float)))
    y = np.concatenate(res)
    out = {"mean_w": float(y.mean()), "rms_w": float(np.sqrt(np.mean(y**2))), "n_blocks": int(y.size),
           "lag1_autocorr": float(np.corrcoef(y[:-1], y[1:])[0, 1]) if y.size > 3 else None,
           "corr": {}}
    for k, v in feats.items():
        x = np.concatenate(v)
        out["corr"][k] = float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 and np.std(y) > 0 else 0.0
    return out


PERIODIC_BAND_S = (20.0, 300.0)   # periods searched for a line: the 10 s blocks resolve them, drifts excluded
PERIODIC_HALF_BINS = 16           # local continuum: mean of the periodogram over +-16 bins, the centre +-1 left out


def periodic_line(residual_w: np.ndarray, dt_s: float, band_s=PERIODIC_BAND_S) -> dict:
    """Strongest spectral line of a power residual (W, per step) against its local continuum.

    Periodogram I(f) of the mean-removed residual; continuum S(f) = mean of I over the n bins 2..h away on
    either side (h = PERIODIC_HALF_BINS, fewer at the low edge, never the DC bin; the centre +-1 left out so
    a line's leakage does not raise its own continuum). For a locally flat spectrum r = I/S ~ F(2, 2n):
    P(r > x) = (1 + x/n)^-n; the most significant of the band's M bins has p = 1 - (1 - P_min)^M (exact
    for white noise). A periodic load (an
    on/off cycle) gives a line far above the continuum of driving dynamics. Returns {"ratio", "period_s",
    "p_value", "n_freq"}."""
    x = np.asarray(residual_w, dtype=float)
    x = x - x.mean()
    f = np.fft.rfftfreq(x.size, d=dt_s)
    band = (f >= 1.0 / band_s[1]) & (f <= 1.0 / band_s[0])
    h = PERIODIC_HALF_BINS
    idx = np.flatnonzero(band)
    if idx.size == 0 or f.size < 2 * h:
        return {"ratio": 0.0, "period_s": None, "p_value": 1.0, "n_freq": 0}
    spec = np.abs(np.fft.rfft(x)) ** 2
    best_p, best = 2.0, (0.0, 0)
    for i in idx:   # continuum bins i-h..i-2 and i+2..i+h, within 1..len-1 (never the DC bin)
        neigh = np.r_[spec[max(1, i - h):max(1, i - 1)], spec[i + 2:min(f.size, i + h + 1)]]
        n = neigh.size
        r = spec[i] / max(float(neigh.mean()), 1e-300)
        p_one = (1.0 + r / n) ** (-n)
        if p_one < best_p:
            best_p, best = p_one, (r, i)
    ratio, k = best
    p = float(-np.expm1(idx.size * np.log1p(-best_p)))
    return {"ratio": float(ratio), "period_s": float(1.0 / f[k]), "p_value": p, "n_freq": int(idx.size)}
