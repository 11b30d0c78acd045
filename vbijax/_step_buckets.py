"""Step-count buckets: nearby speeds and durations share one compiled time loop.

A run's step count fixes the shape of its compiled program, and it follows
the crossing time, so that each new speed of an eager ``vbijax.simulate``
compiled anew (2.5–4 s for the seed half car, against a few milliseconds to
run). Called eagerly, ``simulate`` runs the first step count it meets for a
program (its static options and argument shapes) exactly, and any other
step count on the smallest bucket of at least that many steps
(``run_length``; ``bucket_steps``: four buckets per doubling), with the drive
held at the run's own end time for the extra steps, returning the first
``n_steps + 1`` output times (``trim_steps``). So a repeated call costs its
own run, and a loop over speeds compiles once plus once per bucket. The
steps a run keeps are computed by the same operations as without the extra
ones, whose state never reaches them (the scan is causal). Under a caller's
trace (``jit``, ``vmap``, ``grad``) the run keeps its own step count: the
caller's program is compiled once for its shapes anyway, and should not pay
for extra steps.
"""

from __future__ import annotations

import collections
import dataclasses
from functools import partial

import jax
from jax.extend.core import get_opaque_trace_state

from . import _validate as v

#: Step-count buckets per doubling of ``bucket_steps``: a loop over speeds compiles at most this
#: many programs per factor of two in its crossing times, each running at most 1/4 more steps.
BUCKETS_PER_OCTAVE = 4

#: The ``Result`` fields with one row per output time.
TIME_FIELDS = ("t", "axle_position", "vehicle_displacement", "vehicle_velocity", "vehicle_acceleration",
               "contact_force", "contact_displacement", "road_elevation", "modal_displacement", "modal_velocity",
               "modal_acceleration", "contact_residual", "bridge_displacement_at_points",
               "bridge_velocity_at_points", "bridge_acceleration_at_points", "bending_moment", "shear_force")

_TOP_LEVEL = get_opaque_trace_state()

#: The first step count run per program signature (the most recent ``FIRST_KEPT`` signatures).
_FIRST: collections.OrderedDict = collections.OrderedDict()
FIRST_KEPT = 256


def is_eager(inputs) -> bool:
    """Whether a call with these ``inputs`` (a pytree) runs eagerly: concrete inputs, no trace active."""
    return v.is_concrete(inputs) and get_opaque_trace_state() == _TOP_LEVEL


def bucket_steps(n_steps: int) -> int:
    """The step count an eager run of ``n_steps`` steps compiles for: the smallest
    ``m·2^e ≥ n_steps`` with ``m`` in {4, 5, 6, 7} (three significant bits), so at most 25 %
    more; counts up to 8 are their own bucket.
    """
    if n_steps <= 2 * BUCKETS_PER_OCTAVE:
        return n_steps
    unit = 2 ** (n_steps.bit_length() - 3)
    return -(-n_steps // unit) * unit


def signature(static: tuple, dynamic) -> tuple:
    """What fixes a program's compilation besides its step count: the ``static`` options (hashable)
    and the structure, shapes and dtypes of the ``dynamic`` arguments (a pytree)."""
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    return static, treedef, tuple((getattr(a, "shape", ()), getattr(a, "dtype", type(a))) for a in leaves)


def run_length(n_steps: int, key: tuple) -> int:
    """The steps an eager run of ``n_steps`` steps with program signature ``key`` computes:
    ``n_steps`` for the first step count met with that signature, else ``bucket_steps(n_steps)``."""
    first = _FIRST.setdefault(key, n_steps)
    _FIRST.move_to_end(key)
    while len(_FIRST) > FIRST_KEPT:
        _FIRST.popitem(last=False)
    return n_steps if first == n_steps else bucket_steps(n_steps)


@partial(jax.jit, static_argnames=("n_t",))
def trim_steps(out, n_t: int):
    """The first ``n_t`` output times of a run's histories: a ``Result`` (its ``TIME_FIELDS``) or
    a channel dict ``{name: (n_t', …)}`` (every entry)."""
    if isinstance(out, dict):
        return {k: a[:n_t] for k, a in out.items()}
    return dataclasses.replace(out, **{f: getattr(out, f)[:n_t] for f in TIME_FIELDS if getattr(out, f) is not None})
