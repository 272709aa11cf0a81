"""The step-size controller of every solve: diffrax's PID controller, one step end held
at the start of the analysis window, and the stop of an escaped solve.

The stop was a diffrax ``Event`` on :func:`escaped`; :class:`EscapeStop` reports it as
the controller's result of the accepted step instead, which stops diffrax's loop the
same way (``RESULTS.event_occurred``) without the event's state in the loop
(benchmarks/RESULTS.md, section V).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, PyTree

from ._field import Args

__all__ = [
    "STEPS_PER_TIME_SCALE",
    "AbstractWrappingController",
    "EscapeStop",
    "escaped",
    "max_step",
    "window_controller",
]

#: Steps per time scale of a system's time-dependent forces, at least
#: (``AbstractBeltSystem.time_scale``; a harmonic forcing's period): a step is at most
#: ``time_scale / STEPS_PER_TIME_SCALE`` long. Without it a stuck mass's steps grew to
#: several forcing periods (nothing to control), and a forced Coulomb mass at
#: ``Omega = 20`` stepped over its break-aways (positions 0.19 m off the exact
#: solution; with the cap 1.3e-6). ``hidden_breakaway`` then samples every
#: ``time_scale / 64`` and fits parabolas between the samples.
STEPS_PER_TIME_SCALE: int = 8


def max_step(system, dtype) -> Array | None:
    """The longest step [s] of a solve of ``system``: ``system.time_scale() /``
    :data:`STEPS_PER_TIME_SCALE`, or ``None`` (no limit) when the system has no time
    scale (no force depends on time itself: the paper's system). A numerical choice,
    not part of the model: no gradient flows through it (``jax.grad`` of an amplitude
    with respect to a forcing frequency differentiates the solution, not the steps)."""
    scale = system.time_scale()
    if scale is None:
        return None
    return jax.lax.stop_gradient(jnp.asarray(scale, dtype)) / STEPS_PER_TIME_SCALE


def escaped(y: dict, args: Args) -> Bool[Array, ""]:
    """Whether a state has left the region of interest: any ``q`` not finite or with
    ``|q| > args.escape_radius``."""
    q = y["q"]
    return jnp.any(~jnp.isfinite(q)) | jnp.any(jnp.abs(q) > args.escape_radius)


class AbstractWrappingController(diffrax.AbstractAdaptiveStepSizeController):
    """A step-size controller around another, ``controller``: its tolerances and norm
    are the wrapped one's, and ``wrap`` (diffrax's time direction) reaches it."""

    controller: eqx.AbstractVar[diffrax.AbstractAdaptiveStepSizeController]

    @property
    def rtol(self):
        return self.controller.rtol

    @property
    def atol(self):
        return self.controller.atol

    @property
    def norm(self):  # pyright: ignore[reportIncompatibleMethodOverride]
        return self.controller.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda c: c.controller, self, self.controller.wrap(direction))


class EscapeStop(AbstractWrappingController):
    """``controller``'s steps, and the solve stopped at the first accepted step whose
    end is :func:`escaped` (not finite, or ``|q| > args.escape_radius``; the library's
    state ``{"q", "stuck"}``), with ``diffrax.RESULTS.event_occurred``.

    The same steps and the same final state as ``controller`` with
    ``diffrax.Event(escaped)``, except for a start that has already escaped: the event
    stopped it before its first step, this stops it at the end of its first step (the
    status is ``escaped`` or ``nonfinite`` either way).
    """

    controller: diffrax.AbstractAdaptiveStepSizeController

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        return self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)

    def adapt_step_size(
        self,
        t0,
        t1,
        y0,
        y1_candidate,
        args: Args,
        y_error,
        error_order,
        controller_state: PyTree[Array],
    ):
        keep, next_t0, next_t1, made_jump, state, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state
        )
        stop = keep & escaped(y1_candidate, args)
        result = diffrax.RESULTS.where(stop, diffrax.RESULTS.event_occurred, result)
        return keep, next_t0, next_t1, made_jump, state, result


def window_controller(args: Args, rtol: ArrayLike, atol: ArrayLike, norm, dtype) -> EscapeStop:
    """The controller of a solve of the library's state: diffrax's PID controller on
    ``norm`` with steps of at most :func:`max_step`, a step end held at
    ``args.t_window`` (``ClipStepSizeController``), and :class:`EscapeStop`.

    The clip looks up its index with two small ``while_loop``s per step. A loop-free
    index for the single ``t_window`` was tried four times and gives the same index,
    but without the loops XLA fuses the twin pass's controller arithmetic differently,
    and its rounding changes (benchmarks/RESULTS.md, section AD)."""
    dtmax = max_step(args.system, dtype)
    return EscapeStop(
        diffrax.ClipStepSizeController(
            diffrax.PIDController(rtol=rtol, atol=atol, norm=norm, dtmax=dtmax),
            step_ts=jnp.reshape(jnp.asarray(args.t_window, dtype), (1,)),
        )
    )
