"""How vbijax's time loop batches under ``jax.vmap``.

``vmap`` batches an operation by adding the mapped axis in front. The time
loop is written with batch axes last (``vbijax._small``), where each
operation of a step is an elementwise loop over the scenarios, which
vectorises on CPU whatever the (small) physical sizes; with the axis in front
the innermost loops run over a few modes or axles instead. The wrappers here
give a function its own batching rule (``jax.custom_batching.custom_vmap``)
while leaving differentiation to JAX: the rule is used when the function is
evaluated, and derivatives (forward, reverse, and ``vmap`` of them) are
JAX's own of the plain function, through a ``jax.custom_jvp`` whose rule is
``jax.jvp`` of that function.

* ``vmap_batch_last``: under ``vmap``, move the mapped axis last.
* ``vmap_in_chunks``: under ``vmap``, map over the scenarios in groups
  of a bounded size, one group after the other, so that a group's working
  set stays in cache.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

#: How ``vmap_batch_last`` treats an argument that ``vmap`` does not map.
ARGUMENT_KINDS = ("carry", "const", "shared")


def _on_leaves(fun, tree):
    """``fun`` of the flat leaves of arguments with structure ``tree``. The custom rules below pass
    their own stand-ins (batching flags, symbolic zeros) in the arguments' structure, and the
    physics dataclasses validate what they are built from: they are rebuilt only from real values."""
    return lambda *xs: fun(*jax.tree_util.tree_unflatten(tree, xs))


def split_leading(a, n: int, size: int):
    """``a`` (m, …) with m ≤ n·size as (n, size, …): padded at the end with copies of its last row."""
    pad = n * size - a.shape[0]
    if pad:
        a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)], axis=0)
    return a.reshape((n, size) + a.shape[1:])


def _mapped_with(outs, ins):
    """``outs`` unchanged in value, each made to depend on every leaf of ``ins``.

    The batching rules here map every output. Under ``vmap`` of a
    derivative JAX batches this rule's outputs by their own dependencies
    instead, and the two must agree (a primal output that vmap leaves
    unmapped, e.g. the time grid, would otherwise be mapped on one path and
    not on the other). ``select`` with an all-true predicate keeps the
    value exactly and is removed by XLA.
    """
    firsts = [jnp.ravel(a)[0] for a in ins if jnp.size(a)]
    if not firsts:
        return outs
    anchor = sum(jnp.asarray(f, float) for f in firsts)

    def tie(o):
        o = jnp.asarray(o)
        return jax.lax.select(jnp.ones(o.shape, bool), o, jnp.broadcast_to(anchor.astype(o.dtype), o.shape))

    return jax.tree_util.tree_map(tie, outs)


def _batched_as(evaluate, rule, fun):
    """``evaluate`` (a function of flat leaves) batched by ``rule(batched, axis_size, in_batched,
    *leaves)`` (``batched``: the function itself, for nested ``vmap``), differentiated as ``fun``
    (the same function, plain)."""
    batched = jax.custom_batching.custom_vmap(evaluate)
    batched.def_vmap(lambda axis_size, in_batched, *xs: rule(batched, axis_size, in_batched, *xs))

    @jax.custom_jvp
    def wrapped(*leaves):
        return batched(*leaves)

    def jvp(primals, tangents):
        live = [not isinstance(t, SymbolicZero) for t in tangents]

        def on_live(*xs):
            it = iter(xs)
            return fun(*[next(it) if z else p for p, z in zip(primals, live)])

        # Only the arguments with nonzero tangents are differentiated: what the plain function would cost.
        out, out_dot = jax.jvp(on_live, [p for p, z in zip(primals, live) if z], [t for t, z in zip(tangents, live) if z])
        return _mapped_with(out, primals), out_dot

    wrapped.defjvp(jvp, symbolic_zeros=True)
    return wrapped


def vmap_batch_last(fun, kinds, forward=None):
    """``fun`` whose ``jax.vmap`` adds the mapped axis last, not first.

    ``fun(*args)`` follows ``vbijax._small``'s convention (batch axes
    trail), so batching it by moving every mapped axis last and calling it
    again is correct. ``kinds[i]`` says what an unmapped leaf of argument
    ``i`` becomes: ``"carry"`` broadcast to the batch (a loop state, whose
    type must not change from step to step), ``"const"`` given a trailing
    axis of 1 (it broadcasts against batched data), ``"shared"`` left as it
    is (``fun`` reads it without batch axes, e.g. through
    ``vbijax._small.rpad``). Every output is mapped. Nested ``vmap``
    stacks the axes last in the same way. ``forward``: the same function as
    computed when not differentiated (e.g. a time loop without checkpoints);
    default ``fun``.
    """
    forward = fun if forward is None else forward
    kinds = tuple(kinds)
    for k in kinds:
        if k not in ARGUMENT_KINDS:
            raise ValueError(f"kinds: each must be one of {ARGUMENT_KINDS}, got {k!r}")

    def rule(batched, axis_size, in_batched, *xs, leaf_kinds):
        def move(a, mapped, kind):
            if mapped:
                return jnp.moveaxis(a, 0, -1)
            if kind == "carry":
                return jnp.broadcast_to(a[..., None], a.shape + (axis_size,))
            return a[..., None] if kind == "const" else a

        out = batched(*map(move, xs, in_batched, leaf_kinds))
        out = jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, -1, 0), out)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    def call(*args):
        if len(args) != len(kinds):
            raise ValueError(f"kinds: one per argument, got {len(kinds)} for {len(args)} arguments")
        leaf_kinds = [k for k, a in zip(kinds, args) for _ in jax.tree_util.tree_leaves(a)]
        leaves, tree = jax.tree_util.tree_flatten(args)
        return _batched_as(_on_leaves(forward, tree), partial(rule, leaf_kinds=leaf_kinds),
                           _on_leaves(fun, tree))(*leaves)

    return call


def vmap_in_chunks(fun, size: int):
    """``fun`` whose ``jax.vmap`` over more than ``size`` scenarios maps them
    in consecutive groups of at most ``size`` (a ``lax.map`` over ``vmap``-ed
    groups, the last padded with copies of the last scenario and the padding
    dropped). Same values as ``jax.vmap(fun)``; every output is mapped.
    """
    if size < 1:
        raise ValueError(f"size: must be >= 1, got {size!r}")

    def rule(batched, axis_size, in_batched, *xs, flat_fun):
        n = -(-axis_size // size)
        group = -(-axis_size // n)  # groups as even as they can be: less padding

        def one(parts):
            it = iter(parts)
            full = [next(it) if m else a for a, m in zip(xs, in_batched)]
            return jax.vmap(flat_fun, in_axes=[0 if m else None for m in in_batched])(*full)

        parts = [split_leading(a, n, group) for a, m in zip(xs, in_batched) if m]
        if n == 1:
            out = one([p[0] for p in parts])
        else:
            out = jax.lax.map(one, parts)
            out = jax.tree_util.tree_map(lambda a: a.reshape((n * group,) + a.shape[2:])[:axis_size], out)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    def call(*args):
        leaves, tree = jax.tree_util.tree_flatten(args)
        flat_fun = _on_leaves(fun, tree)
        return _batched_as(flat_fun, partial(rule, flat_fun=flat_fun), flat_fun)(*leaves)

    return call
