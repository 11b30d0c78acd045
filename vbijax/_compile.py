"""XLA compiler options of vbijax's jitted entry points.

Small time loops as one kernel. XLA's CPU runtime executes a program as a
graph of "thunks", one per fused operation, at a cost of some tens of
nanoseconds each: a time step of the seed half car is 16 such operations
forward and ~65 in reverse, each doing less arithmetic than its dispatch
costs. XLA can instead compile a ``while`` loop whose per-iteration memory
traffic is small into one function (its ``small while loop hoisting``,
governed by the backend option ``xla_cpu_small_while_loop_byte_threshold``,
which JAX's per-jit ``compiler_options`` cannot set). Importing vbijax adds
``--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1e8``
to ``XLA_FLAGS`` (``SMALL_LOOP_FLAG``) unless the variable already sets
backend options, ``VBIJAX_KEEP_XLA_FLAGS=1`` is set, or JAX's CPU backend
was already started (then a warning says so: import vbijax first). Measured
on the seed half car (12 modes, 2-core CPU): one crossing 2.8 → 0.9 ms, its
gradient over the 50 factors 9.2 → 2.4 ms (with the checkpointing that suits
it, ``vbijax._simulate.auto_checkpoint``), a sweep ~5 % faster. The
threshold (10⁸ bytes per iteration) keeps the heaviest loops, e.g. a
1 024-scenario ``vmap`` over all 99 modes, on the thunk runtime, whose
parallel execution of independent operations is faster there (74–78 against
66 crossings/s).

The time loop of a sweep steps a chunk of scenarios with its scenario axis
last: every operation of a step is a small reduction or elementwise loop over
(n, chunk) arrays. On CPU, XLA (jax ≥ 0.8) hands such reductions to YNNPACK
custom fusions by default, whose per-call overhead dominates at these sizes:
with them off, the seed half-car sweep (12 modes, chunks of 256) runs 1.7×
faster (425 → 731 crossings/s on the 2-core development CPU; single crossings
are unaffected). They are applied only where the default backend is the CPU
and the call is compiled at top level (JAX refuses compiler options on a jit
nested in a user's own ``jit``, where the user's options rule, see
``CPU_COMPILER_OPTIONS``).
"""

from __future__ import annotations

import functools
import os
import re
import warnings

import jax

#: What importing vbijax adds to ``XLA_FLAGS`` (module docstring).
SMALL_LOOP_FLAG = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=100000000"


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except (ImportError, AttributeError):  # pragma: no cover - depends on the JAX version
        return False


def _add_small_loop_flag() -> bool:
    """Add ``SMALL_LOOP_FLAG`` where allowed; whether small loops run as single kernels on CPU."""
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("VBIJAX_KEEP_XLA_FLAGS") or "xla_backend_extra_options" in flags:
        match = re.search(r"xla_cpu_small_while_loop_byte_threshold=(\d+)", flags)
        return bool(match and int(match.group(1)) > 0)
    if _backend_started():
        warnings.warn("vbijax was imported after JAX started its backend, so its time loops are not compiled "
                      "as single kernels (several times slower on CPU); import vbijax before running JAX "
                      f"computations, or set XLA_FLAGS={SMALL_LOOP_FLAG}", RuntimeWarning, stacklevel=3)
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {SMALL_LOOP_FLAG}".strip()
    return True


_SMALL_LOOPS = _add_small_loop_flag()


def small_loops() -> bool:
    """True where the time loops run as single kernels: on CPU, with the option (module docstring) in force."""
    return _SMALL_LOOPS and jax.default_backend() == "cpu"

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
    """``jax.jit`` that adds ``CPU_COMPILER_OPTIONS`` when called at top level.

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
