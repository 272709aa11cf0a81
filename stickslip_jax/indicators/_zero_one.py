"""The 0-1 test for chaos (Gottwald and Melbourne) on the positions sampled at a
coarse step.

G. A. Gottwald and I. Melbourne, *A new test for chaos in deterministic systems*,
Proc. R. Soc. A 460 (2004) 603-611; *On the implementation of the 0-1 test for chaos*,
SIAM J. Appl. Dyn. Syst. 8 (2009) 129-145 (the correlation method).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..numerics import NullMonitor, solve_copies
from ._base import AbstractIndicator, Variable, failed_attrs, integer, number, status_variable

__all__ = ["ZeroOneTest", "zero_one_frequencies", "zero_one_test"]


def zero_one_test(
    phi: Float[Array, " N"], c: Float[Array, " nc"], ncut: int | None = None
) -> Array:
    r"""Gottwald-Melbourne 0-1 test for chaos of a sampled series, correlation method.

    For each frequency ``c``: the translation variables
    :math:`p_c(n) + i q_c(n) = \sum_{j \le n} \phi_j e^{i j c}`, their mean-square
    displacement :math:`M_c(n) = \langle |z(j + n) - z(j)|^2 \rangle_j` (average over
    the ``N - n`` available ``j``, computed by FFT) for ``n = 1..ncut`` (default
    ``N // 10``), the standard regularisation
    :math:`D_c(n) = M_c(n) - \langle\phi\rangle^2 (1 - \cos nc) / (1 - \cos c)` and
    :math:`K_c = \mathrm{corr}(n, D_c(n))`. Returns the median of :math:`K_c` over
    ``c``, clipped to ``[0, 1]``: near 0 for regular (periodic, quasi-periodic)
    series, near 1 for chaotic ones. Choose ``c`` in ``(pi/5, 4 pi/5)`` (resonances at
    ``c`` near 0 and pi) and a sampling step that does not oversample the flow.
    """
    n = phi.shape[0]
    ncut = max(2, n // 10) if ncut is None else int(ncut)
    if not 2 <= ncut < n:
        raise ValueError(f"`ncut` must lie in [2, N) = [2, {n}), got {ncut}.")
    dtype = phi.dtype
    cdtype = jnp.complex128 if dtype == jnp.float64 else jnp.complex64
    j = jnp.arange(1, n + 1, dtype=dtype)
    mean = jnp.mean(phi)
    lags = jnp.arange(1, ncut + 1)
    lf = lags.astype(dtype)
    counts = (n - lags).astype(dtype)
    xc = lf - jnp.mean(lf)

    def k_of(cc):
        rot = jax.lax.complex(jnp.cos(j * cc), jnp.sin(j * cc)).astype(cdtype)
        z = jnp.cumsum(phi.astype(cdtype) * rot)
        a2 = jnp.real(z * jnp.conj(z))
        f = jnp.fft.fft(z, 2 * n)
        r = jnp.fft.ifft(f * jnp.conj(f))[:n]  # r[m] = sum_j z[j + m] conj(z[j])
        csum = jnp.concatenate([jnp.zeros((1,), dtype), jnp.cumsum(a2)])
        s_tail = csum[-1] - csum[lags]  # sum_{j >= m} |z_j|^2
        s_head = csum[n - lags]  # sum_{j < N - m} |z_j|^2
        msd = (s_tail + s_head - 2 * jnp.real(r[lags])) / counts
        dd = msd - mean * mean * (1 - jnp.cos(lf * cc)) / (1 - jnp.cos(cc))
        yc = dd - jnp.mean(dd)
        den = jnp.sqrt(jnp.sum(xc * xc) * jnp.sum(yc * yc))
        return jnp.where(den > 0, jnp.sum(xc * yc) / jnp.where(den > 0, den, 1), 0)

    return jnp.clip(jnp.median(jax.vmap(k_of)(c)), 0, 1)


def _point_by_point(fn):
    """``fn`` whose ``vmap`` is a loop over the batch (``lax.map``): each series is then
    computed by the same program whatever batch it is in.

    Under a plain ``vmap`` XLA compiles the test for the batch's width, and its FFT's
    vectorised and scalar paths and its reductions round differently from one width to
    another: ``K`` moved by up to 2e-15 with the sweep's chunk size."""
    f = jax.custom_batching.custom_vmap(fn)

    @f.def_vmap
    def rule(axis_size, in_batched, *args):
        mapped = [a for a, batched in zip(args, in_batched, strict=True) if batched]

        def one(xs):
            it = iter(xs)
            return f(*(next(it) if b else a for a, b in zip(args, in_batched, strict=True)))

        return jax.lax.map(one, mapped), True

    return f


def _zero_one_per_oscillator(x: Float[Array, "N n"], cs: Float[Array, " nc"]) -> Array:
    """:func:`zero_one_test` of each column of ``x``."""
    return jax.vmap(lambda phi: zero_one_test(phi, cs), in_axes=1)(x)


def zero_one_frequencies(n_c: int, seed: int, dtype) -> Array:
    """``n_c`` frequencies drawn uniformly in ``(pi/5, 4 pi/5)`` (deterministic)."""
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.uniform(math.pi / 5, 4 * math.pi / 5, n_c), dtype)


class ZeroOneTest(AbstractIndicator):
    r"""Gottwald-Melbourne 0-1 test for chaos on ``x_i`` sampled at a coarse step.

    A separate solve of the nominal trajectory from ``y0`` is sampled at
    ``t_k = transient + k * sampling_step``, ``k = 0 .. samples - 1``; the observable
    is ``phi_k = x_i(t_k)``, per oscillator; ``K_i`` is the median over ``n_c``
    frequencies ``c`` in ``(pi/5, 4 pi/5)`` (fixed by ``seed``) of the correlation
    method (see :func:`zero_one_test`). Data variable ``zero_one`` (per oscillator,
    K in [0, 1]; regular near 0, chaotic near 1).

    **The sampling step matters.** The test assumes that the samples decorrelate:
    sampling a continuous flow much faster than its oscillations makes ``phi`` look
    smooth and gives ``K`` near 0 even for chaos (a step of 0.25 s, 4000 samples,
    gives ``K = 0.04 .. 0.26`` at three points of the section T02 = 19.62 with
    ``lambda = 0.12 .. 0.15 s-1``, where the default gives 0.89 .. 0.99). The default step
    of 2 s is of the order of the oscillation period (``2 pi / omega``, 2-4 s here):
    with it ``K < 0.15`` at the paper's regular points of Figs. 9-11, and at the 15
    points of the coarse sections with ``lambda > 0.08 s-1`` the larger ``K_i`` is
    0.70 .. 0.99 (above 0.89 at 14). The test also needs a long record:
    the default 500 samples span 1000 s after the transient, far beyond the paper's
    60 s window (which sampled at 2 s gives 30 samples, too few): at the periodic point
    of Fig. 9 ``K = (0.98, 0.97)`` with ``samples = 50`` (the smallest allowed), (0.45,
    0.30) with 100, (0.15, 0.13) with 150, 0.03 with 250 and 0 with 500. The verdict is
    about that record, so transient chaos that dies out within it counts as regular. In
    float32 the solve of the paper's system does not reach 558 s (``samples = 250``;
    ``zero_one_status`` 1 and ``K`` NaN at Figs. 7 and 9, even at ``max_steps = 2e6``);
    358 s (150 samples) it does: use float64 for this test.

    **Known false positives.** A periodic orbit whose period is long compared with the
    lag range ``ncut * sampling_step`` (100 s by default), or whose sampled sequence
    aliases to a slow drift, looks like diffusion and gets ``K`` near 1. On the coarse
    sections of ``benchmarks/indicators.py`` (154 points each) the 0-1 test alone calls
    4 (T02 = 19.62) and 17 (T01 = 29.43) points chaotic that the twin, orbit and
    Lyapunov indicators all call regular, mostly at slow belt speeds (``v0 = 0.1``,
    stick phases over 5 s) and at ``v0 = 1.3 .. 1.9``; at two of them, (0.1, 29.43, 45)
    (``K = 0.98``) and (1.6, 29.43, 30) (``K = 0.79``), the exact event-driven
    reference shows that a ``1e-9`` separation does not grow over 420 s. Use it as a
    cross-check of the other indicators rather than alone.

    **Options:** ``samples`` (static, default 500), ``sampling_step`` [s] (default 2),
    ``transient`` [s] (default the protocol's ``t_transient``), ``n_c`` (static, default
    100), ``seed`` (static, default 0).
    """

    name: ClassVar[str] = "zero_one"
    uses_twin: ClassVar[bool] = False
    samples: int = eqx.field(default=500, static=True)
    sampling_step: Any = 2.0
    transient: Any = None
    n_c: int = eqx.field(default=100, static=True)
    seed: int = eqx.field(default=0, static=True)

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "ZeroOneTest"
        samples = integer(owner, "samples", self.samples, 50)
        n_c = integer(owner, "n_c", self.n_c, 1)
        seed = integer(owner, "seed", self.seed, 0)
        step = number(owner, "sampling_step", self.sampling_step)
        tr = t_transient if self.transient is None else self.transient
        tr = number(owner, "transient", tr, allow_zero=True)
        dt = np.dtype(dtype)
        return ZeroOneTest(
            samples=samples,
            sampling_step=jnp.asarray(step, dt),
            transient=jnp.asarray(tr, dt),
            n_c=n_c,
            seed=seed,
        )

    def config(self):
        return {
            "zero_one_samples": self.samples,
            "zero_one_sampling_step": float(self.sampling_step),
            "zero_one_transient": float(self.transient),
            "zero_one_n_c": self.n_c,
            "zero_one_seed": self.seed,
        }

    def variables(self):
        return (
            Variable(
                "zero_one",
                {
                    "long_name": "0-1 test for chaos K of x_i (Gottwald-Melbourne, correlation "
                    "method)",
                    "units": "1",
                    "valid_min": 0.0,
                    "valid_max": 1.0,
                    **failed_attrs("float", "zero_one_status"),
                },
                per_oscillator=True,
            ),
            status_variable("zero_one_status", "solver status of the 0-1 test's solve"),
        )

    def twin_times(self, protocol):
        return None

    def compute(self, point):
        """``zero_one`` (K per oscillator; NaN where this solve failed) and its status."""
        q0 = point.protocol.y0
        dtype = q0.dtype
        ts = self.transient + self.sampling_step * jnp.arange(self.samples, dtype=dtype)
        zargs = dataclasses.replace(point.args, t_window=self.transient, t_end=ts[-1])
        out = solve_copies(
            q0[None],
            zargs,
            solver=point.numerics.solver,
            monitor=NullMonitor(),
            rtol=point.numerics.rtol,
            atol=point.numerics.atol,
            max_steps=point.numerics.max_steps,
            ts=ts,
        )
        x = out.ys["q"][:, 0, 0::2]
        cs = zero_one_frequencies(self.n_c, self.seed, dtype)
        k = _point_by_point(_zero_one_per_oscillator)(x, cs)
        return {"zero_one": jnp.where(out.status != 0, jnp.nan, k), "zero_one_status": out.status}
