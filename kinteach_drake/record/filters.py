"""The signal filter of the recorded data: one Butterworth low-pass, run
zero-phase on a whole recording (contact detection, the path) or causally
from rest, as a sensor of that bandwidth would report a signal live."""

from __future__ import annotations

import math
import numbers

import numpy as np
from scipy import signal

from kinteach_drake.robot import is_real


def low_pass(raw, rate_hz, cutoff_hz, order=2, *, causal: bool = False,
             name: str = "cutoff_hz", padlen: int | None = None,
             edges: str = "pad") -> np.ndarray:
    """Butterworth low-pass of order ``order`` and cutoff ``cutoff_hz`` (Hz)
    of the samples ``raw`` (N × …, along axis 0, uniformly sampled at
    ``rate_hz`` Hz).

    By default zero-phase (``scipy.signal.filtfilt``: no lag, for whole
    recordings), the ends padded by odd reflection over ``padlen`` samples
    (default: scipy's, three filter lengths; a few time constants of the
    filter keep its start-up transient out of the result). With
    ``edges="gust"`` the initial conditions are Gustafsson's instead (the
    forward and backward passes agree at both ends): no transient, and,
    unlike odd reflection, a noisy first or last sample does not anchor
    the result. With ``causal`` the filter runs forward only
    (``sosfilt``), starting at rest at the first sample: what a force
    sensor of that bandwidth reports.

    Raises ValueError naming ``name`` for a cutoff that is not below the
    Nyquist frequency (half of ``rate_hz``), and for a bad rate, order or
    sample array.
    """
    if not (is_real(rate_hz) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be a sampling rate > 0 Hz, got "
                         f"{rate_hz!r}")
    if not (is_real(cutoff_hz) and cutoff_hz > 0):
        raise ValueError(f"{name}: must be a cutoff > 0 Hz, got "
                         f"{cutoff_hz!r}")
    if not (isinstance(order, numbers.Integral) and not isinstance(
            order, bool) and 1 <= order <= 8):
        raise ValueError(f"order: expected an integer 1..8, got {order!r}")
    raw = np.asarray(raw, dtype=float)
    if raw.ndim == 0 or raw.shape[0] < 2:
        raise ValueError("raw: need at least 2 samples along axis 0")
    if cutoff_hz >= 0.5 * rate_hz:
        raise ValueError(
            f"{name}: {cutoff_hz:g} Hz must be below the Nyquist frequency "
            f"{0.5 * rate_hz:.4g} Hz (half the {rate_hz:.4g} Hz sampling "
            "rate)")
    if causal:
        sos = signal.butter(order, cutoff_hz, fs=rate_hz, output="sos")
        return signal.sosfilt(sos, raw - raw[0], axis=0) + raw[0]
    b, a = signal.butter(order, cutoff_hz / (0.5 * rate_hz))
    if edges == "gust":
        return signal.filtfilt(b, a, raw, axis=0, method="gust")
    if edges != "pad":
        raise ValueError(f"edges: expected 'pad' or 'gust', got {edges!r}")
    if padlen is None:
        padlen = 3 * max(len(a), len(b))
    padlen = min(int(padlen), len(raw) - 1)
    return signal.filtfilt(b, a, raw, axis=0, padlen=padlen)
