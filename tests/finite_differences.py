"""Directional derivatives by Richardson-extrapolated central differences, with an error bound.

A gradient test compares ``∇f·d`` with a difference quotient. Its tolerance
must cover the quotient's two errors, both from theory:

* truncation. The central difference ``D(h) = (f(x+hd) − f(x−hd)) / 2h`` is
  ``f' + f'''h²/6 + O(h⁴)``; Richardson's ``R = (4 D(h/2) − D(h)) / 3`` cancels
  the h² term, so its truncation is ``O(h⁴)``, far below that of ``D(h/2)``.
  ``|R − D(h/2)|`` (the h² term of ``D(h/2)``) is therefore a safe bound on
  the truncation of ``R``.
* round-off. Every evaluation of ``f`` carries an absolute error of at most
  ``δ = ρ·|f(x)|``, with ρ the forward model's relative round-off floor. In
  ``R`` it is amplified to at most ``(4·2δ/h + 2δ/2h)/3 = 3δ/h``.

``ρ`` is :data:`ROUND_OFF`. The forward model's floor is set by the modal
eigensolve (``eigh`` of the FE matrices, condition ~1e6 between the lowest and
highest modes) and the cancellation of large modal terms into small vehicle
accelerations. Measured as the spread (max − min) of 17 evaluations at
arguments that differ by up to 8e-15 relative, on a 2-core AMD EPYC (AVX2, no
AVX-512): 5.1e-10 of the identification objective of ``test_objective``
(standard deviation 1.4e-10), 6.4e-11 of the ``Σ a²`` loss of
``test_autodiff``; about 1e-10 was measured on an AVX-512 CPU. :data:`ROUND_OFF`
takes 2e-9, four times the largest spread, so that another CPU's vector width
or summation order cannot fail a test. The quotient's step is then chosen so
that both errors are small against the derivative: h ~ 1e-3 of the argument's
scale makes ``3δ/h`` ~ 6e-6·|f|.

A plain ``D(h)`` at h = 1e-5 (what tests used before) has round-off ``δ/h`` ~
1e-4·|f| with this floor: at 1e-10 it already reaches 1e-5 of the derivative,
and a tolerance of 1e-6 fails on one CPU and passes on another.
"""

from __future__ import annotations

import numpy as np

#: Relative round-off floor of one evaluation of a loss of the forward model (see the module docstring).
ROUND_OFF = 2e-9


def _along(f, x, d, s):
    return float(f(x + s * d))


def richardson(f, x, d, h):
    """``(R, bound)``: Richardson's estimate of ``∇f(x)·d`` and the bound on its error.

    ``f`` maps an array (or scalar) to a scalar; ``d`` is the direction, of
    ``x``'s shape; ``h`` the outer step. Five evaluations of ``f``.
    """
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    f0 = _along(f, x, d, 0.0)
    wide = (_along(f, x, d, h) - _along(f, x, d, -h)) / (2 * h)
    narrow = (_along(f, x, d, h / 2) - _along(f, x, d, -h / 2)) / h
    estimate = (4 * narrow - wide) / 3
    bound = abs(estimate - narrow) + 3 * ROUND_OFF * abs(f0) / h
    return estimate, bound


def assert_directional_derivative(derivative, f, x, d, h, what="", scale=None, sharpness=1e-4):
    """Assert ``derivative`` (the AD value of ``∇f(x)·d``) equals the difference quotient within its bound.

    Also asserts that the bound is a real test: below ``sharpness`` times
    ``scale`` (default: the derivative's magnitude; pass the gradient's largest
    component when checking small components).
    """
    estimate, bound = richardson(f, x, d, h)
    derivative = float(derivative)
    scale = max(abs(derivative), abs(estimate)) if scale is None else scale
    assert bound < sharpness * scale, (what, "the step leaves too wide a bound", bound, estimate)
    assert abs(derivative - estimate) <= bound, (what, derivative, estimate, bound)


def unit(x, i):
    """The unit vector along component ``i`` of an array shaped like ``x``."""
    e = np.zeros(np.shape(x))
    e.flat[i] = 1.0
    return e
