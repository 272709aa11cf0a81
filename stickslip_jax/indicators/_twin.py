"""The paper's twin-trajectory test (Awrejcewicz, Dzyubak & Grebogi 2005, eqs. (3), (6))."""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from ._base import AbstractIndicator, Variable, flags, safe_ratio

__all__ = ["TwinTest", "twin_verdict"]


def twin_verdict(point):
    """``(divergence, chaotic)`` per oscillator of the shared twin solve: eq. (6),
    ``D_i = max |x_i - x~_i| / A_i > alpha``."""
    divergence = safe_ratio(point.twin.acc, point.amplitude)
    return divergence, divergence > point.protocol.alpha


class TwinTest(AbstractIndicator):
    r"""The paper's twin-trajectory test; no options of its own.

    The twin starts with the protocol's ``twin_components`` shifted by
    ``perturbation * A_i`` and is integrated with the nominal trajectory (same steps);

    .. math:: D_i = \max_{t \in [t_1, T]} |x_i(t) - \tilde x_i(t)| / A_i,

    oscillator ``i`` is chaotic when ``D_i > alpha`` (eq. (6)). Outputs ``divergence``
    and ``chaotic`` per oscillator and ``hyperchaotic`` (at least two oscillators
    chaotic: the paper's "both" for its two masses; never for one mass). Transient chaos
    counts as chaotic, as does a twin that settles on the nominal's limit cycle with a
    phase shift (see :class:`~stickslip_jax.OrbitTest`).
    """

    name: ClassVar[str] = "twin"
    uses_twin: ClassVar[bool] = True

    def resolve(self, *, t_transient, t_end, dtype):
        return self

    def config(self):
        return {}

    def variables(self):
        return (
            Variable(
                "divergence",
                {
                    "long_name": "twin divergence max |x_i - x~_i| / A_i over the analysis window",
                    "units": "1",
                },
                per_oscillator=True,
            ),
            Variable(
                "chaotic",
                {
                    "long_name": "chaotic by the twin-trajectory test (divergence > alpha)",
                    "units": "1",
                    **flags(("regular", "chaotic")),
                },
                per_oscillator=True,
                kind="flag",
            ),
            Variable(
                "hyperchaotic",
                {
                    "long_name": "at least two oscillators chaotic (hyper-chaos)",
                    "units": "1",
                    **flags(("false", "true")),
                },
                per_oscillator=False,
                kind="flag",
            ),
        )

    def twin_times(self, protocol):
        return None

    def compute(self, point):
        divergence, chaotic = twin_verdict(point)
        return {
            "divergence": divergence,
            "chaotic": chaotic,
            "hyperchaotic": jnp.sum(chaotic.astype(jnp.int32)) >= 2,
        }
