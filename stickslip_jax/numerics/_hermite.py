"""Extrema of the cubic Hermite interpolant of a step (for amplitudes and divergences)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = ["hermite_extrema", "hermite_value", "refined_max", "soft_max"]


def hermite_value(p0, p1, m0, m1, h, s):
    """The cubic Hermite interpolant of a step of length ``h`` at normalised time ``s``."""
    s2 = s * s
    s3 = s2 * s
    return (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * h * m0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * h * m1
    )


def hermite_extrema(
    p0: Float[Array, "*s"],
    p1: Float[Array, "*s"],
    m0: Float[Array, "*s"],
    m1: Float[Array, "*s"],
    h: Float[ArrayLike, ""],
) -> tuple[Float[Array, "*s"], Float[Array, "*s"]]:
    """Minimum and maximum over a step of the cubic Hermite interpolant.

    The interpolant matches values ``p0, p1`` and derivatives ``m0, m1`` at the ends of a
    step of length ``h``; its extrema are at the ends or at the real roots in ``(0, 1)``
    of its derivative (a quadratic in the normalised time). Accurate to ``O(h^4)``.
    """
    a = 6 * p0 + 3 * h * m0 - 6 * p1 + 3 * h * m1
    b = -6 * p0 - 4 * h * m0 + 6 * p1 - 2 * h * m1
    c = h * m0
    disc = b * b - 4 * a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0))
    # Numerically stable roots; degenerate (linear) case handled by the second form.
    qq = -0.5 * (b + jnp.where(b >= 0, sq, -sq))
    safe_a = jnp.where(a == 0, 1, a)
    safe_qq = jnp.where(qq == 0, 1, qq)
    r1 = jnp.where(a == 0, jnp.where(b == 0, -1, -c / jnp.where(b == 0, 1, b)), qq / safe_a)
    r2 = jnp.where(qq == 0, -1, c / safe_qq)

    lo = jnp.minimum(p0, p1)
    hi = jnp.maximum(p0, p1)
    for r in (r1, r2):
        inside = (disc >= 0) & (r > 0) & (r < 1)
        val = hermite_value(p0, p1, m0, m1, h, jnp.clip(r, 0, 1))
        lo = jnp.where(inside, jnp.minimum(lo, val), lo)
        hi = jnp.where(inside, jnp.maximum(hi, val), hi)
    return lo, hi


def _hermite_slope(p0, p1, m0, m1, h, s):
    s2 = s * s
    return (
        (6 * s2 - 6 * s) * p0
        + (3 * s2 - 4 * s + 1) * h * m0
        + (-6 * s2 + 6 * s) * p1
        + (3 * s2 - 2 * s) * h * m1
    )


def _hermite_curvature(p0, p1, m0, m1, h, s):
    return (12 * s - 6) * p0 + (6 * s - 4) * h * m0 + (6 - 12 * s) * p1 + (6 * s - 2) * h * m1


def refined_max(x: Float[Array, " n"], u: Float[Array, " n"], h) -> Float[Array, ""]:
    """Max of the cubic Hermite interpolant near the largest sample (envelope-exact).

    The bracketing interval is chosen from the sign of the velocity at the largest
    sample; the interior maximiser ``s*`` is found by Newton's method on the
    interpolant's slope with ``stop_gradient`` (so the derivative is the interpolated
    sensitivity at ``s*``, the envelope theorem). An extremum at the window boundary
    (no interior stationary point) returns the boundary sample.
    """
    n = x.shape[0]
    xs = jax.lax.stop_gradient(x)
    us = jax.lax.stop_gradient(u)
    k = jnp.argmax(xs)
    right = us[k] > 0  # the maximum lies after sample k
    lo = jnp.clip(jnp.where(right, k, k - 1), 0, n - 2)
    p0, p1, m0, m1 = xs[lo], xs[lo + 1], us[lo], us[lo + 1]
    # Newton on the slope from the largest sample's end; clipped to the interval.
    s = jnp.where(lo == k, 0.0, 1.0).astype(x.dtype)
    for _ in range(8):
        g = _hermite_slope(p0, p1, m0, m1, h, s)
        c = _hermite_curvature(p0, p1, m0, m1, h, s)
        step = jnp.where(c < 0, -g / jnp.where(c < 0, c, -1.0), 0.0)
        s = jnp.clip(s + step, 0.0, 1.0)
    interior = (m0 >= 0) & (m1 <= 0)  # a stationary point inside the interval
    s = jnp.where(interior, s, jnp.where(lo == k, 0.0, 1.0).astype(x.dtype))
    s = jax.lax.stop_gradient(s)
    return hermite_value(x[lo], x[lo + 1], u[lo], u[lo + 1], h, s)


def soft_max(x: Float[Array, " n"], tau) -> Float[Array, ""]:
    return tau * (jax.nn.logsumexp(x / tau) - jnp.log(jnp.asarray(x.shape[0], x.dtype)))
