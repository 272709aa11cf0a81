"""Chaos as a probability: the paper's twin test repeated for an ensemble of twins in
seeded pseudo-random directions, integrated together with the nominal trajectory."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..monitors import DivergenceMonitor
from ..numerics import solve_copies
from ._base import (
    AbstractIndicator,
    Variable,
    failed_attrs,
    flags,
    integer,
    number,
    safe_ratio,
    status_variable,
)

__all__ = [
    "VERDICT_MEANINGS",
    "EnsembleTest",
    "ensemble_directions",
    "ensemble_offsets",
    "natural_frequencies",
]

#: ``chaos_verdict`` values 0, 1, 2.
VERDICT_MEANINGS: tuple[str, ...] = ("regular", "uncertain", "chaotic")
#: The status variable of the ensemble's solve.
STATUS = "ensemble_status"


def ensemble_directions(seed: int, n_twins: int, n: int) -> np.ndarray:
    """Unit directions of the twins' offsets, shape ``(n_twins, n, 2)``: for twin ``k``
    and oscillator ``i`` the point ``(cos theta, sin theta)`` of the unit circle of the
    ``(x_i, x_i' / omega_i)`` plane, ``theta`` uniform in ``[0, 2 pi)``.

    From ``numpy.random.default_rng(seed)`` alone (drawn row by row, so the first ``k``
    twins of a larger ensemble are those of ``n_twins = k``): the same on every device,
    batch and grid point, and reproducible by the exact reference.
    """
    seed = integer("ensemble_directions", "seed", seed, 0)
    n_twins = integer("ensemble_directions", "n_twins", n_twins, 1)
    n = integer("ensemble_directions", "n", n, 1)
    theta = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, size=(n_twins, n))
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def natural_frequencies(system, q0: Array) -> Array:
    r"""``omega_i = sqrt(-dF_i/dx_i / m_i)`` [s-1] of the applied forces at ``(t, q) =
    (0, q0)`` (the diagonal of the stiffness), ``1`` where that is not positive (a mass
    without a spring)."""
    x, v = q0[0::2], q0[1::2]
    jac = jax.jacfwd(lambda xx: system.applied_forces(jnp.zeros((), q0.dtype), xx, v))(x)
    k = -jnp.diagonal(jac)
    w2 = k / system.masses().astype(q0.dtype)
    return jnp.where(w2 > 0, jnp.sqrt(jnp.where(w2 > 0, w2, 1)), 1).astype(q0.dtype)


def ensemble_offsets(directions, amplitude, perturbation, omega):
    """The twins' initial offsets ``(n_twins, 2 n)`` from :func:`ensemble_directions`:
    ``perturbation * A_i * (cos theta, omega_i sin theta)`` in ``(x_i, x_i')``."""
    scale = perturbation * amplitude
    d = jnp.asarray(directions, scale.dtype)
    dx = d[..., 0] * scale[None]
    dv = d[..., 1] * (scale * omega)[None]
    out = jnp.stack([dx, dv], axis=-1).reshape(d.shape[0], 2 * d.shape[1])
    return jnp.where(jnp.isfinite(out), out, 0)


class EnsembleTest(AbstractIndicator):
    r"""The paper's twin test for an ensemble of ``n_twins`` twins: a chaos probability.

    Twin ``k`` starts at ``y0`` shifted, for every oscillator ``i``, by
    ``perturbation * A_i * (cos theta_ki, omega_i sin theta_ki)`` in ``(x_i, x_i')``:
    the paper's size (0.5 % of the nominal amplitude ``A_i`` of the nominal pass), in a
    pseudo-random direction of the ``(x_i, x_i' / omega_i)`` plane
    (:func:`ensemble_directions`, from ``seed`` only). Each twin is integrated with
    the nominal trajectory as in the twin test (a solve of two copies with its own
    step-size sequence), the ``n_twins`` pairs vmapped in the same batch; then

    .. math:: D_{k,i} = \max_{t \in [t_1, T]} |x_i(t) - \tilde x_{k,i}(t)| / A_i,
              \quad p_i = \#\{k : D_{k,i} > \alpha\} / n_{twins}.

    **Velocity scale.** A position offset ``dx`` and a velocity offset ``omega dx``
    are the same size on an oscillation of angular frequency ``omega`` (``A`` and
    ``A omega`` are the amplitudes of ``x`` and ``x'``), so the direction is uniform in
    ``(x, x' / omega)``. ``omega_i`` is by default the natural frequency
    ``sqrt(-dF_i/dx_i / m_i)`` of the applied forces at the initial state
    (:func:`natural_frequencies`; the paper's system: 2.21 and 1.62 s-1; ``1`` s-1 for a
    mass without a spring), or ``velocity_scale`` [s-1] for every mass.

    **Outputs** (per oscillator): ``chaos_probability`` ``p_i``, its binomial standard
    error ``sqrt(p (1 - p) / n_twins)``, ``divergence_median`` (median of ``D_k,i`` over
    the twins) and ``chaos_verdict``: ``regular`` where ``p_i <= p_regular``,
    ``chaotic`` where ``p_i >= p_chaotic``, else ``uncertain``; and the solve's
    ``ensemble_status``. Where that solve failed the point's ``status`` may be 0: the
    floats are NaN and ``chaos_verdict`` is 0 (no result, not ``regular``), so select
    ``ensemble_status == 0`` too (the variables' ``ancillary_variables`` name it).

    **Cost** (``benchmarks/ensemble_cost.py``, 48 section points, CPU time): about 0.6
    twin tests per twin, 19x the twin test alone for 32 twins. One solve of all
    ``1 + n_twins`` copies (one step-size sequence) was measured 3.4-4.5x slower than
    the vmapped pairs: it needs the steps of every copy's stick transitions. The point's
    ``n_steps`` does not count the ensemble's steps.

    **Validation:** at the paper's named points and four weakly chaotic points the
    probabilities agree with the exact reference's ensembles (same offsets,
    :func:`stickslip_jax.testing.reference_ensemble`) within twice their binomial error.

    **Options:** ``n_twins`` (static, default 32), ``seed`` (static, default 0),
    ``p_regular`` (default 0.1), ``p_chaotic`` (default 0.9), ``velocity_scale``
    (default ``None``: the natural frequencies).
    """

    name: ClassVar[str] = "ensemble"
    uses_twin: ClassVar[bool] = False
    n_twins: int = eqx.field(default=32, static=True)
    seed: int = eqx.field(default=0, static=True)
    p_regular: Any = 0.1
    p_chaotic: Any = 0.9
    velocity_scale: Any = None

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "EnsembleTest"
        n_twins = integer(owner, "n_twins", self.n_twins, 1)
        seed = integer(owner, "seed", self.seed, 0)
        lo = number(owner, "p_regular", self.p_regular, allow_zero=True)
        hi = number(owner, "p_chaotic", self.p_chaotic)
        if not lo < hi <= 1:
            raise ValueError(
                f"{owner}: need 0 <= p_regular < p_chaotic <= 1, got p_regular = {lo!r}, "
                f"p_chaotic = {hi!r}."
            )
        dt = np.dtype(dtype)
        vs = self.velocity_scale
        if vs is not None:
            vs = jnp.asarray(number(owner, "velocity_scale", vs), dt)
        return EnsembleTest(
            n_twins=n_twins,
            seed=seed,
            p_regular=jnp.asarray(lo, dt),
            p_chaotic=jnp.asarray(hi, dt),
            velocity_scale=vs,
        )

    def config(self):
        vs = self.velocity_scale
        return {
            "ensemble_n_twins": self.n_twins,
            "ensemble_seed": self.seed,
            "ensemble_p_regular": float(self.p_regular),
            "ensemble_p_chaotic": float(self.p_chaotic),
            "ensemble_velocity_scale": "natural" if vs is None else float(vs),
        }

    def variables(self):
        # A failed ensemble solve leaves the point's own status at 0: say so (its
        # verdict's placeholder 0 reads "regular").
        def per_osc(name, long_name, **kw):
            attrs = {"long_name": long_name, "units": "1", **failed_attrs("float", STATUS)}
            return Variable(name, attrs, True, **kw)

        return (
            per_osc(
                "chaos_probability",
                "fraction of the ensemble's twins with divergence > alpha",
            ),
            per_osc(
                "chaos_probability_error",
                "binomial standard error of chaos_probability, sqrt(p (1 - p) / n_twins)",
            ),
            per_osc(
                "divergence_median",
                "median over the ensemble's twins of max |x_i - x~_k,i| / A_i",
            ),
            Variable(
                "chaos_verdict",
                {
                    "long_name": "chaos verdict of the twin ensemble (by chaos_probability)",
                    "units": "1",
                    **flags(VERDICT_MEANINGS),
                    **failed_attrs("flag", STATUS),
                },
                per_oscillator=True,
                kind="flag",
            ),
            status_variable(STATUS, "solver status of the twin ensemble's solve"),
        )

    def twin_times(self, protocol):
        return None

    def compute(self, point):
        """The ensemble's outputs (floats NaN where its solve failed) and its status."""
        q0 = point.protocol.y0
        dtype = q0.dtype
        n = q0.shape[0] // 2
        omega = (
            natural_frequencies(point.system, q0)
            if self.velocity_scale is None
            else jnp.full((n,), self.velocity_scale, dtype)
        )
        directions = jnp.asarray(ensemble_directions(self.seed, self.n_twins, n), dtype)
        offsets = ensemble_offsets(
            directions, point.amplitude, point.protocol.perturbation, omega
        ).astype(dtype)

        def pair(offset):
            return solve_copies(
                jnp.stack([q0, q0 + offset]),
                point.args,
                solver=point.numerics.solver,
                monitor=DivergenceMonitor(),
                rtol=point.numerics.rtol,
                atol=point.numerics.atol,
                max_steps=point.numerics.max_steps,
            )

        out = jax.vmap(pair)(offsets)
        statuses = out.status
        status = statuses[jnp.argmax(statuses != 0)]
        d = safe_ratio(out.acc, point.amplitude[None])
        # k / n_twins correctly rounded, from a table: XLA compiles the mean's division
        # by the constant n_twins to a product with 1 / n_twins (3 of 10 twins gave
        # 0.30000000000000004, above p_regular = 0.3).
        count = jnp.sum(d > point.protocol.alpha, axis=0)
        fractions = np.arange(self.n_twins + 1, dtype=dtype) / np.dtype(dtype).type(self.n_twins)
        p = jnp.asarray(fractions)[count]
        err = jnp.sqrt(p * (1 - p) / self.n_twins)
        verdict = jnp.where(p <= self.p_regular, 0, jnp.where(p >= self.p_chaotic, 2, 1)).astype(
            jnp.int8
        )
        failed = status != 0
        nan = jnp.asarray(jnp.nan, dtype)
        return {
            "chaos_probability": jnp.where(failed, nan, p),
            "chaos_probability_error": jnp.where(failed, nan, err),
            "divergence_median": jnp.where(failed, nan, jnp.median(d, axis=0)),
            "chaos_verdict": jnp.where(failed, jnp.int8(0), verdict),
            "ensemble_status": status,
        }
