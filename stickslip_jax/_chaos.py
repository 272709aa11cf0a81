"""More chaos indicators: Benettin's largest Lyapunov exponent, a phase-aware twin test
and the 0-1 test for chaos (draft core)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import diffrax
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jaxtyping import Array, ArrayLike, Float, PyTree

from ._solve import AbstractMonitor, invalidate_fsal

# --------------------------------------------------------------------------------------
# Benettin's method: the renormalisation core shared by both solvers
# --------------------------------------------------------------------------------------


def benettin_init(t0: ArrayLike, renormalisation: ArrayLike, dtype) -> dict[str, Array]:
    """The accumulator of Benettin's method at the start of a solve."""
    t0 = jnp.asarray(t0, dtype)
    return {
        "log_sum": jnp.zeros((), dtype),
        "t_ref": jnp.asarray(jnp.nan, dtype),
        "next": t0 + jnp.asarray(renormalisation, dtype),
        "started": jnp.zeros((), jnp.bool_),
        "count": jnp.zeros((), jnp.int32),
    }


def benettin_renormalise(
    acc: dict[str, Array],
    t1: ArrayLike,
    y: Float[Array, "2 n"],
    renormalisation: ArrayLike,
    separation: ArrayLike,
    transient: ArrayLike,
) -> tuple[dict[str, Array], Float[Array, "2 n"]]:
    """One step end of Benettin's method on a nominal ``y[0]`` and perturbed ``y[1]``.

    When the step end ``t1`` reaches the next renormalisation time (or first passes
    ``transient``), the separation ``d = |y[1] - y[0]|`` is rescaled back to
    ``separation``; after the transient ``log(d / separation)`` is accumulated. The
    next renormalisation is due ``renormalisation`` after ``t1`` (actual step ends, not
    a fixed grid, so the elapsed time is exact).
    """
    dtype = y.dtype
    d0 = jnp.asarray(separation, dtype)
    diff = y[1] - y[0]
    d = jnp.sqrt(jnp.sum(diff * diff))
    d = jnp.maximum(d, jnp.finfo(dtype).tiny)
    start_now = ~acc["started"] & (t1 >= transient)
    due = t1 >= acc["next"]
    renorm = start_now | due
    gain = jnp.where(acc["started"] & due, jnp.log(d / d0), 0)
    started = acc["started"] | start_now
    new = {
        "log_sum": acc["log_sum"] + gain,
        "t_ref": jnp.where(start_now, jnp.asarray(t1, dtype), acc["t_ref"]),
        "next": jnp.where(renorm, t1 + jnp.asarray(renormalisation, dtype), acc["next"]),
        "started": started,
        "count": acc["count"] + (acc["started"] & due).astype(jnp.int32),
    }
    scale = jnp.where(renorm, d0 / d, jnp.ones((), dtype))
    y_new = jnp.stack([y[0], y[0] + scale * diff])
    return new, y_new


def benettin_exponent(
    acc: dict[str, Array], y_final: Float[Array, "2 n"], t_end: ArrayLike, separation: ArrayLike
) -> Array:
    """``(sum log(d_k / d0) + log(d_end / d0)) / (t_end - t_ref)`` [1/time]."""
    dtype = y_final.dtype
    diff = y_final[1] - y_final[0]
    d = jnp.maximum(jnp.sqrt(jnp.sum(diff * diff)), jnp.finfo(dtype).tiny)
    total = acc["log_sum"] + jnp.log(d / jnp.asarray(separation, dtype))
    elapsed = jnp.asarray(t_end, dtype) - acc["t_ref"]
    ok = acc["started"] & (elapsed > 0)
    return jnp.where(ok, total / jnp.where(ok, elapsed, 1), jnp.nan)


class LyapunovMonitor(AbstractMonitor):
    """Benettin's renormalisation of copy 1 against copy 0 of a stick-slip solve.

    The analysis starts at ``args.t_window`` (the Lyapunov transient).
    """

    renormalisation: Float[Array, ""]
    separation: Float[Array, ""]

    def init(self, t0, y0, args):
        return benettin_init(t0, self.renormalisation, y0["q"].dtype)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return acc

    def adjust_state(self, acc, t0, t1, y1, args):
        acc, q = benettin_renormalise(
            acc, t1, y1["q"], self.renormalisation, self.separation, args.t_window
        )
        return acc, {"q": q, "stuck": y1["stuck"]}


class _BenettinSolver(diffrax.AbstractAdaptiveSolver):
    """A diffrax solver on a pair ``(2, n)`` that renormalises ``y[1]`` at step ends."""

    solver: diffrax.AbstractAdaptiveSolver
    renormalisation: Float[Array, ""]
    separation: Float[Array, ""]
    transient: Float[Array, ""]

    term_structure: ClassVar = diffrax.AbstractTerm

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        acc = benettin_init(t0, self.renormalisation, y0.dtype)
        return self.solver.init(terms, t0, t1, y0, args), acc

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner_state, acc = solver_state
        y1, y_error, dense_info, inner_state, result = self.solver.step(
            terms, t0, t1, y0, args, inner_state, made_jump
        )
        acc, y1_new = benettin_renormalise(
            acc, t1, y1, self.renormalisation, self.separation, self.transient
        )
        inner_state = invalidate_fsal(inner_state, jnp.any(y1_new != y1))
        return y1_new, y_error, dense_info, (inner_state, acc), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


def lyapunov_exponent(
    vector_field: Callable[[Any, Array, Any], Array],
    y0: ArrayLike,
    args: PyTree = None,
    *,
    t_transient: float,
    t_end: float,
    renormalisation: float = 1.0,
    separation: float = 1e-8,
    direction: ArrayLike | None = None,
    solver: diffrax.AbstractAdaptiveSolver | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    max_steps: int = 1_000_000,
) -> Array:
    """Largest Lyapunov exponent of a smooth ODE ``y' = vector_field(t, y, args)``."""
    y0 = jnp.asarray(y0)
    dtype = y0.dtype
    if direction is None:
        direction = jnp.ones_like(y0)
    direction = jnp.asarray(direction, dtype)
    direction = direction / jnp.sqrt(jnp.sum(direction * direction))
    sep = jnp.asarray(separation, dtype)
    pair = jnp.stack([y0, y0 + sep * direction])

    def pair_field(t, y, a):
        return jax.vmap(vector_field, in_axes=(None, 0, None))(t, y, a)

    bsolver = _BenettinSolver(
        diffrax.Tsit5() if solver is None else solver,
        jnp.asarray(renormalisation, dtype),
        sep,
        jnp.asarray(t_transient, dtype),
    )
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=rtol, atol=atol),
        step_ts=jnp.reshape(jnp.asarray(t_transient, dtype), (1,)),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(pair_field),
        bsolver,
        t0=jnp.zeros((), dtype),
        t1=jnp.asarray(t_end, dtype),
        dt0=None,
        y0=pair,
        args=args,
        saveat=diffrax.SaveAt(t1=True, solver_state=True),
        stepsize_controller=controller,
        max_steps=max_steps,
    )
    _, acc = sol.solver_state
    y_final = jtu.tree_map(lambda a: a[-1], sol.ys)
    return benettin_exponent(acc, y_final, t_end, sep)


# --------------------------------------------------------------------------------------
# 0-1 test
# --------------------------------------------------------------------------------------


def zero_one_test(
    phi: Float[Array, " N"], c: Float[Array, " nc"], ncut: int | None = None
) -> Array:
    """Gottwald-Melbourne 0-1 test, correlation method, median over ``c``."""
    n = phi.shape[0]
    ncut = max(2, n // 10) if ncut is None else ncut
    dtype = phi.dtype
    j = jnp.arange(1, n + 1, dtype=dtype)
    mean = jnp.mean(phi)
    lags = jnp.arange(1, ncut + 1)

    def k_of(cc):
        p = jnp.cumsum(phi * jnp.cos(j * cc))
        q = jnp.cumsum(phi * jnp.sin(j * cc))

        def msd(lag):
            idx = jnp.arange(n)
            valid = idx < n - lag
            src = jnp.minimum(idx + lag, n - 1)
            dp = p[src] - p
            dq = q[src] - q
            s = jnp.sum(jnp.where(valid, dp * dp + dq * dq, 0))
            return s / (n - lag).astype(dtype)

        m = jax.vmap(msd)(lags)
        lf = lags.astype(dtype)
        vosc = mean * mean * (1 - jnp.cos(lf * cc)) / (1 - jnp.cos(cc))
        dd = m - vosc
        x = lf - jnp.mean(lf)
        y = dd - jnp.mean(dd)
        den = jnp.sqrt(jnp.sum(x * x) * jnp.sum(y * y))
        return jnp.where(den > 0, jnp.sum(x * y) / jnp.where(den > 0, den, 1), 0)

    kc = jax.vmap(k_of)(c)
    return jnp.clip(jnp.median(kc), 0, 1)


def zero_one_cs(n_c: int, seed: int, dtype) -> Array:
    key = jax.random.PRNGKey(seed)
    return jax.random.uniform(key, (n_c,), dtype=dtype, minval=math.pi / 5, maxval=4 * math.pi / 5)


# --------------------------------------------------------------------------------------
# Orbit distance
# --------------------------------------------------------------------------------------


def _points_to_polyline(points, line, block: int):
    """Minimum distance of each point of ``points`` (m, k) to the polyline ``line`` (n, k)."""
    a = line[:-1]
    b = line[1:]
    ab = b - a
    ab2 = jnp.sum(ab * ab, axis=-1)
    safe = jnp.where(ab2 > 0, ab2, 1)
    m = points.shape[0]
    nb = -(-m // block)
    pad = nb * block - m
    pts = jnp.concatenate([points, jnp.repeat(points[-1:], pad, axis=0)]) if pad else points
    pts = pts.reshape(nb, block, points.shape[1])

    def one(blk):
        ap = blk[:, None, :] - a[None, :, :]
        s = jnp.clip(jnp.sum(ap * ab[None], axis=-1) / safe[None], 0, 1)
        s = jnp.where(ab2[None] > 0, s, 0)
        r = ap - s[..., None] * ab[None]
        return jnp.min(jnp.sum(r * r, axis=-1), axis=1)

    d2 = jax.lax.map(one, pts).reshape(-1)[:m]
    return jnp.sqrt(d2)


def hausdorff_polyline(p, q, block: int = 16):
    """Symmetric Hausdorff distance between the polylines ``p`` (n, k) and ``q`` (m, k)."""
    return jnp.maximum(
        jnp.max(_points_to_polyline(q, p, block)), jnp.max(_points_to_polyline(p, q, block))
    )
