"""Checks of a system before anything is traced: its methods' shapes and its laws'
declarations."""

import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np

from ._base import AbstractBeltSystem, AbstractFriction
from ._parameters import is_concrete

__all__ = ["check_shapes"]


def check_shapes(system: AbstractBeltSystem) -> None:
    """Check, before anything is traced, that ``system``'s methods return what the
    solvers expect: ``n`` a positive int; ``belt_velocity()`` a scalar; ``masses()``
    and ``applied_forces(t, x, x')`` arrays of shape ``(n,)``; ``friction()`` one
    :class:`AbstractFriction` or a tuple of ``n``; ``initial_state()`` ``2 n`` numbers;
    ``time_scale()`` positive or ``None``.

    A wrong shape would otherwise be broadcast silently (one force for every mass) or
    fail deep inside JAX. Raises ``TypeError`` or ``ValueError`` naming the method."""
    owner = type(system).__name__
    n = system.n
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise TypeError(f"{owner}.n must be a positive int (the number of masses), got {n!r}.")
    laws = system.friction()
    if isinstance(laws, tuple):
        bad = [law for law in laws if not isinstance(law, AbstractFriction)]
        if bad or len(laws) != n:
            raise TypeError(
                f"{owner}.friction() must return one models.AbstractFriction or a tuple of "
                f"n = {n} of them, got a tuple of {len(laws)}"
                + (f" holding {bad[0]!r}" if bad else "")
                + "."
            )
    elif not isinstance(laws, AbstractFriction):
        raise TypeError(
            f"{owner}.friction() must return one models.AbstractFriction or a tuple of "
            f"n = {n} of them, got {laws!r}."
        )
    y0 = system.initial_state()
    if np.shape(y0) != (2 * n,):
        raise ValueError(
            f"{owner}.initial_state() must give 2 n = {2 * n} numbers, got shape {np.shape(y0)}."
        )
    zeros = jnp.zeros((n,), jnp.asarray(0.0).dtype)

    def shape_of(method: str, *args) -> tuple[int, ...]:
        out = jax.eval_shape(lambda: getattr(system, method)(*args))
        if not isinstance(out, jax.ShapeDtypeStruct):
            raise TypeError(
                f"{owner}.{method}() must return one array, got {jtu.tree_structure(out)}; "
                "wrap a list of values in jnp.stack or jnp.array."
            )
        return out.shape

    for method, args, want in (
        ("belt_velocity", (), ()),
        ("masses", (), (n,)),
        ("applied_forces", (zeros[0], zeros, zeros), (n,)),
        ("friction_forces", (zeros, zeros), (n,)),
    ):
        got = shape_of(method, *args)
        if got != want:
            raise ValueError(
                f"{owner}.{method}() must return shape {want} (n = {n} masses), got shape {got}."
            )
    for law in laws if isinstance(laws, tuple) else (laws,):
        _check_continuity(law)
    scale = system.time_scale()
    if scale is not None and is_concrete(scale) and not np.all(np.asarray(scale) > 0):
        raise ValueError(
            f"{owner}.time_scale() must be positive [s] (a forcing's period; infinite for "
            f"none) or None, got {scale!r}."
        )


def _check_continuity(law: AbstractFriction) -> None:
    """A law declaring ``continuous_at_breakaway`` must have ``F_s = T(0+, 1)`` (at its
    concrete values; a traced law is not checked)."""
    if not type(law).continuous_at_breakaway:
        return
    limit, at_zero = law.static_limit(), law(jnp.zeros(()), jnp.ones(()))
    if not (is_concrete(limit) and is_concrete(at_zero)):
        return
    limit, at_zero = np.asarray(limit, np.float64), np.asarray(at_zero, np.float64)
    if np.any(np.abs(limit - at_zero) > 1e-9 * np.maximum(1.0, np.abs(limit))):
        raise ValueError(
            f"{type(law).__name__} declares continuous_at_breakaway = True, but its "
            f"static_limit() {limit} differs from T(0+, s=1) = {at_zero}: remove the "
            "declaration (the default False is right for any law)."
        )
