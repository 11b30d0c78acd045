"""XLA compiler options of vbijax's jitted entry points.

The time loop of a sweep steps a chunk of scenarios with its scenario axis
last: every operation of a step is a small reduction or elementwise loop over
(n, chunk) arrays. On CPU, XLA (jax ≥ 0.8) hands such reductions to YNNPACK
custom fusions by default, whose per-call overhead dominates at these sizes:
with them off, the seed half-car sweep (12 modes, chunks of 256) runs 1.7×
faster (425 → 731 crossings/s on the 2-core development CPU; single crossings
are unaffected). They are applied only where the default backend is the CPU
and the call is compiled at top level (JAX refuses compiler options on a jit
nested in a user's own ``jit``, where the user's options rule, see
:data:`CPU_COMPILER_OPTIONS`).
"""

from __future__ import annotations

import functools

import jax

try:  # where JAX's internals move, lose the options, never the call
    from jax._src.core import trace_state_clean as _top_level
except ImportError:  # pragma: no cover - depends on the JAX version
    def _top_level() -> bool:
        return False

#: XLA options vbijax compiles its own entry points with on CPU; pass them to
#: your own ``jax.jit(..., compiler_options=vb.CPU_COMPILER_OPTIONS)`` around
#: a batched simulation to get the same speed.
CPU_COMPILER_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


def jit(fun=None, **jit_kwargs):
    """``jax.jit`` that adds :data:`CPU_COMPILER_OPTIONS` when called at top level.

    Two jitted versions of ``fun`` share its static configuration: one with
    the options (used when the call is not itself being traced) and a plain
    one (used inside a caller's ``jit``/``vmap``/``grad``). ``_cache_size()``
    counts the compilations of both.
    """
    if fun is None:
        return functools.partial(jit, **jit_kwargs)
    tuned = jax.jit(fun, compiler_options=CPU_COMPILER_OPTIONS, **jit_kwargs)
    plain = jax.jit(fun, **jit_kwargs)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        on_cpu = jax.default_backend() == "cpu"
        return (tuned if on_cpu and _top_level() else plain)(*args, **kwargs)

    call._cache_size = lambda: tuned._cache_size() + plain._cache_size()
    call.tuned, call.plain = tuned, plain
    return call
