"""What importing vbijax changes in the process: two XLA options, through ``XLA_FLAGS``.

This is the only process-wide state vbijax touches. Both options are read by
XLA when JAX starts its backend, so they apply to every program of the
process, a user's own ``jax.jit(jax.vmap(vb.simulate))`` included: vbijax's
entry points compile with no options of their own.

* ``--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1e8``
  (:data:`SMALL_LOOP_FLAG`). XLA's CPU runtime executes a program as a graph
  of "thunks", one per fused operation, at some tens of nanoseconds each,
  more than the arithmetic of most of a time step's operations. A ``while``
  loop whose per-iteration memory traffic is below the threshold is compiled
  into one function instead. The threshold keeps the heaviest loops (a batch
  of a thousand scenarios over all modes) on the thunk runtime, whose
  parallel execution of independent operations is faster there.
* ``--xla_cpu_experimental_ynn_fusion_type=`` (:data:`NO_YNN_FLAG`, jaxlib ≥
  0.8). By default XLA's CPU compiler hands small reductions to YNNPACK
  custom fusions, whose per-call overhead dominates at the sizes of a time
  step (a few modes × a group of scenarios); with them off, the loops are
  plain fused loops.

Each flag is added unless ``XLA_FLAGS`` already sets that option (the user's
value is kept), and neither is added when ``VBIJAX_KEEP_XLA_FLAGS=1`` is set.
They take effect only if vbijax is imported before JAX starts its backend
(before the first array is created): import vbijax first, or set the flags
yourself. Neither changes results beyond round-off; both change speed only.
The measured effect is on the docs' performance page.
"""

from __future__ import annotations

import importlib.metadata
import os
import re

import jax

#: The small-loop option vbijax adds to ``XLA_FLAGS`` (module docstring).
SMALL_LOOP_FLAG = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=100000000"
#: The option that turns YNNPACK fusions off (module docstring).
NO_YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type="


def jaxlib_at_least(major: int, minor: int) -> bool:
    """Whether the installed jaxlib is at least ``major.minor`` (False if unknown): whether it knows an XLA
    option that version introduced (an unknown XLA flag aborts the process)."""
    try:
        version = tuple(int(p) for p in importlib.metadata.version("jaxlib").split(".")[:2])
    except (importlib.metadata.PackageNotFoundError, ValueError):
        return False
    return version >= (major, minor)


def _add_flags() -> bool:
    """Add the flags where allowed (module docstring); whether small loops are then compiled as single kernels."""
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("VBIJAX_KEEP_XLA_FLAGS"):
        added = []
    else:
        added = [flag for flag, option in ((SMALL_LOOP_FLAG, "xla_backend_extra_options"),
                                           (NO_YNN_FLAG, "xla_cpu_experimental_ynn_fusion_type"))
                 if option not in flags and (flag != NO_YNN_FLAG or jaxlib_at_least(0, 8))]
    if added:
        flags = " ".join([flags, *added]).strip()
        os.environ["XLA_FLAGS"] = flags
    match = re.search(r"xla_cpu_small_while_loop_byte_threshold=(\d+)", flags)
    return bool(match and int(match.group(1)) > 0)


_SMALL_LOOPS = _add_flags()


def small_loops() -> bool:
    """True where the time loops run as single kernels: on CPU, with the small-loop option in ``XLA_FLAGS``.

    Chooses layouts and checkpointing that suit single kernels; where vbijax
    was imported after JAX started its backend the option is not in force and
    these choices cost speed, never accuracy.
    """
    return _SMALL_LOOPS and jax.default_backend() == "cpu"
