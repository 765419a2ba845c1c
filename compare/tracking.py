"""Does m track the contact anisotropy? Numbers for the verdict (pure functions on arrays)."""
from __future__ import annotations

import numpy as np


def sign_change_travel(x, y) -> float:
    """First x at which y changes sign (linear interpolation between samples); NaN if it never does."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    if y.size < 2:
        return float("nan")
    s = np.sign(y)
    idx = np.nonzero(s[1:] * s[:-1] < 0)[0]
    if s[0] == 0:
        return float(x[0])
    if idx.size == 0:
        zero = np.nonzero(s == 0)[0]
        return float(x[zero[0]]) if zero.size else float("nan")
    i = idx[0]
    return float(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


def agreement(m_model, m_data) -> dict:
    """Pearson correlation and RMS difference over all rings and frames."""
    a = np.asarray(m_model, float).ravel()
    b = np.asarray(m_data, float).ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size < 3:
        return {"n": int(a.size), "pearson_r": float("nan"), "rms": float("nan")}
    r = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")
    return {"n": int(a.size), "pearson_r": r, "rms": float(np.sqrt(np.mean((a - b) ** 2)))}
