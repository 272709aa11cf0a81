"""Python tracing done once per signature: a function traced into a jaxpr once and the
jaxpr reused, inlined, wherever the function is called again with the same static
parts and array shapes.

diffrax traces the body of its step loop three times per solve (twice in
``eqx.filter_eval_shape``, to learn which of its values stay static, then for the
loop); each trace re-runs the step's Python code, the model's vector field at every
stage included. ``jax.jit(..., inline=True)`` caches the trace and
inlines the cached jaxpr into the caller, so the program (and its arithmetic) is the
one written out, and only the Python work is saved (benchmarks/RESULTS.md, section V).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.tree_util as jtu

__all__ = ["traced_once"]

#: What tracing a function raises where it needs the value of an array it was given.
_NEEDS_CONCRETE = (
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerArrayConversionError,
    jax.errors.TracerIntegerConversionError,
)


def traced_once(fn: Callable) -> Callable:
    """``fn`` (positional arguments, any pytrees) with its trace cached: the JAX arrays
    of the arguments are traced, everything else (Python numbers and bools, modules'
    static fields, functions) is a static part of the cache key. Arguments with a part
    that cannot be hashed (a NumPy array, which ``fn`` may use at trace time, or a
    user's module holding a list as a static field) are passed to ``fn`` as they are,
    uncached; so are arguments whose arrays ``fn`` reads in Python (``int(n)`` or
    ``if flag:`` on a concrete array of a user's module), which tracing them would
    refuse.
    """

    @functools.partial(jax.jit, static_argnums=1, inline=True)
    def run(dynamic, static):
        treedef, is_array, others = static
        dynamic, others = iter(dynamic), iter(others)
        leaves = [next(dynamic) if a else next(others) for a in is_array]
        return fn(*jtu.tree_unflatten(treedef, leaves))

    @functools.wraps(fn)
    def wrapper(*args):
        leaves, treedef = jtu.tree_flatten(args)
        is_array = tuple(isinstance(leaf, jax.Array) for leaf in leaves)
        dynamic = [leaf for leaf, a in zip(leaves, is_array, strict=True) if a]
        others = tuple(leaf for leaf, a in zip(leaves, is_array, strict=True) if not a)
        static = (treedef, is_array, others)
        try:
            hash(static)
        except TypeError:
            return fn(*args)
        try:
            return run(dynamic, static)
        except _NEEDS_CONCRETE:
            # ``fn`` reads one of its arrays in Python (``int(n)``): as it was, uncached.
            return fn(*args)

    return wrapper
