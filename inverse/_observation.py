"""What a data logger records of the model's response: the model step apart from the record's.

The model integrates at its own step ``dt`` (s); a record is sampled every
``stride·dt`` (s), ``stride`` a whole number, behind the logger's anti-alias
filter. The model's history is compared with it as the logger would have
recorded it:

    â(t_k) = Σ_j h_j · a_model(t_k − j·dt),   t_k = k·stride·dt,

with ``h`` the logger's filter on the model grid: a zero-phase (delay-
compensated linear-phase) Blackman-windowed sinc low-pass at the record's
``Measurement.cutoff`` (Hz), as the decimation filters of data loggers are;
no filter (``cutoff=None``: the record holds point samples of the response).
The history is extended past its ends by odd reflection, as
``Measurement.resample`` extends a record (``odd_reflection``).

The default model step (``default_model_step``) is chosen for accuracy: the
largest step that divides every record's step and keeps the accumulated
phase error of the vehicle's highest mode over the longest crossing,
``|ω̄ − ω|·T``, within ``PHASE_DRIFT`` rad (``ω̄`` the frequency the
integrator reproduces, ``vbijax.HHT.frequency_error``); for a model that
extrapolates in the step (``inverse.ModelSettings.extrapolate``), the largest
whose double divides every record's step too.
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import jax.numpy as jnp

from ._measurement import _lowpass_taps, odd_reflection

#: Accumulated phase error (rad) of the vehicle's highest mode over the crossing that the default model step allows:
#: the step's dt² error biases an identified zone's shape and severity; on the campaign benchmark, against data
#: finer in time than any model step, 0.0235 rad (0.25 ms) made a 30 % zone 17 % and 0.0059 rad (0.125 ms) 27 %
#: (the identification page).
PHASE_DRIFT = 0.006


def logger_taps(cutoff: float | None, dt: float) -> tuple | None:
    """The logger's filter on the model grid ``dt`` (s): Blackman-windowed sinc at ``cutoff`` (Hz), unit DC gain.

    ``None`` for ``cutoff=None`` (point samples). A tuple, so that it can be
    static in a compiled program.
    """
    if cutoff is None:
        return None
    # Model samples per half period of the cutoff: the resampling filter of Measurement.resample.
    return tuple(float(x) for x in _lowpass_taps(1.0 / (2.0 * float(cutoff) * float(dt))))


def observe(history, taps: tuple | None, stride: int, n: int):
    """The record the logger would have made of ``history`` (n_model, n_ch): (n, n_ch).

    Filtered by ``taps`` (module docstring) and sampled every ``stride``
    model steps from t = 0; differentiable (a JAX convolution).
    """
    if taps is not None:
        h = jnp.asarray(taps, dtype=history.dtype)
        padded = odd_reflection(history, (h.size - 1) // 2, jnp)
        history = jnp.stack([jnp.convolve(padded[:, c], h, mode="valid") for c in range(history.shape[1])], axis=1)
    return history[::stride][:n]


def common_step(steps) -> Fraction:
    """The largest step (s, as a fraction) that divides every step of ``steps`` (s)."""
    fractions = [Fraction(float(s)).limit_denominator(10**9) for s in steps]
    numerator = math.gcd(*(f.numerator * (math.lcm(*(g.denominator for g in fractions)) // f.denominator)
                           for f in fractions))
    return Fraction(numerator, math.lcm(*(f.denominator for f in fractions)))


def default_model_step(record_steps, highest_frequency: float, duration: float, integrator, pair: bool = False
                       ) -> float:
    """The default model step (s): the largest that divides every record step and keeps the phase drift bound.

    ``record_steps`` (s) of the records; ``highest_frequency`` (Hz) of the
    vehicles' modes on rigid ground; ``duration`` (s) of the longest
    crossing; ``integrator`` the time integrator (module docstring).
    ``pair``: twice the step must divide every record step too (the
    Richardson pair of ``ModelSettings.extrapolate``).
    """
    base = common_step(record_steps)
    omega = 2.0 * math.pi * float(highest_frequency)
    for k in range(2 if pair else 1, 129 if pair else 65, 2 if pair else 1):
        dt = float(base / k)
        if abs(integrator.frequency_error(omega * dt)) * omega * duration <= PHASE_DRIFT:
            return dt
    warnings.warn(f"dt: even {dt:.3g} s ({base / dt:.0f}th of the records' common step) drifts the phase of the "
                  f"vehicle's {highest_frequency:.3g} Hz mode by more than {PHASE_DRIFT} rad over {duration:.3g} s; "
                  "using it",
                  RuntimeWarning, stacklevel=3)
    return dt
