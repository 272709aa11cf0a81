"""Single-trajectory solves inside diffrax: the projected solver and in-loop monitors.

The regularised system (``_field.vector_field``) is integrated by an explicit adaptive
Runge-Kutta method of diffrax wrapped in :class:`ProjectedSolver`: after every step the
wrapper projects the state onto the sticking manifold and updates a *monitor*, a small
accumulator carried in the solver state (diffrax keeps the previous solver state when a
step is rejected, so only accepted steps are accumulated). The indicators are
therefore reductions accumulated inside the solver loop: no trajectory is stored and
memory does not grow with the time horizon.
"""

import abc
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax.numpy as jnp
import jax.tree_util as jtu
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float, PyTree

from ..models import has_static_excess
from ._controller import STEPS_PER_TIME_SCALE, window_controller
from ._field import Args, hidden_breakaway, hidden_stick, project, project_initial, vector_field
from ._rk import invalidate_fsal, positions_velocities_step, reset_fsal, straight_line_capable
from ._tracing import traced_once

__all__ = [
    "STATUS_MEANINGS",
    "AbstractMonitor",
    "AbstractWrappingSolver",
    "NullMonitor",
    "ProjectedSolver",
    "SolveOutput",
    "solve_copies",
    "step_checks",
]

#: A step to a state that is not finite is rejected unless it is at most this many
#: units in the last place of its end time long (or of 1 s, near ``t = 0``): a trial
#: step's stages may leave the domain of a user's forces while the trajectory does not
#: (``tests/test_solve.py``); a solve whose state is not finite however short the step
#: ends ``nonfinite`` within a few dozen rejected steps. The check costs about 2 % of
#: the section's steady time on one core (measured side by side, seven rounds).
NONFINITE_STEP_ULPS: int = 100

#: Status flags of a solve (CF ``flag_meanings``, values 0..4).
STATUS_MEANINGS: tuple[str, ...] = (
    "ok",
    "max_steps_reached",
    "nonfinite",
    "escaped",
    "solver_error",
)


class AbstractMonitor(eqx.Module):
    """A reduction accumulated over the accepted steps of a solve.

    ``init`` builds the accumulator from the (projected) initial state; ``update`` folds
    in one accepted step ``[t0, t1]`` with its start ``y0``, its raw end ``y1_raw``
    (before the projection) and its projected end ``y1``; ``adjust_state`` may then
    modify the projected end state (e.g. the renormalisation of a separation in
    Benettin's method) and returns the accumulator and the state.
    """

    @abc.abstractmethod
    def init(self, t0: ArrayLike, y0: dict, args: Args) -> PyTree[Array]:
        """The accumulator at the start of the solve."""

    @abc.abstractmethod
    def update(
        self,
        acc: PyTree[Array],
        t0: ArrayLike,
        t1: ArrayLike,
        y0: dict,
        y1_raw: dict,
        y1: dict,
        args: Args,
    ) -> PyTree[Array]:
        """The accumulator after the step ``[t0, t1]``."""

    @abc.abstractmethod
    def adjust_state(
        self, acc: PyTree[Array], t0: ArrayLike, t1: ArrayLike, y1: dict, args: Args
    ) -> tuple[PyTree[Array], dict]:
        """``(acc, y1)``, possibly modified; a modified state invalidates the FSAL cache."""


class NullMonitor(AbstractMonitor):
    """Accumulates nothing and changes nothing (used by :func:`~stickslip_jax.simulate`)."""

    def init(self, t0, y0, args):
        return ()

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return ()

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1


class AbstractWrappingSolver(diffrax.AbstractAdaptiveSolver):
    """An adaptive diffrax solver around another, ``solver``: its interpolation, order,
    error order and ``func`` are the wrapped one's. A subclass adds a field ``solver``
    and defines ``init`` and ``step`` (e.g. a step of ``solver`` followed by a change
    of its end, as :class:`ProjectedSolver` does)."""

    solver: eqx.AbstractVar[diffrax.AbstractAdaptiveSolver]

    term_structure: ClassVar = diffrax.AbstractTerm

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


class ProjectedSolver(AbstractWrappingSolver):
    """An explicit adaptive diffrax solver followed by the sticking projection.

    Each step makes one step of ``solver``, projects its end onto the sticking state
    (see ``_field.project``), invalidates the solver's FSAL cache where the projection
    changed the state, and folds the step into ``monitor``. Error estimates, order and
    interpolation are those of ``solver``. For diffrax's explicit Runge-Kutta solvers
    (``_rk.straight_line_capable``) the step is taken in straight-line code on the
    positions and velocities alone, the stick flags held over the step (their
    derivative is zero); any other solver's own ``step`` is used on the whole state.
    """

    solver: diffrax.AbstractAdaptiveSolver
    monitor: AbstractMonitor

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(terms, t0, t1, y0, args), self.monitor.init(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        return _projected_step(self, terms, t0, t1, y0, args, solver_state, made_jump)


@traced_once
def _projected_step(projected: ProjectedSolver, terms, t0, t1, y0, args, solver_state, made_jump):
    """``projected.step`` (traced once per signature: diffrax traces its loop body three
    times)."""
    inner_state, acc = solver_state
    if straight_line_capable(projected.solver, terms, t0, t1, y0, args):
        step = positions_velocities_step(
            projected.solver, terms, t0, t1, y0, args, inner_state, made_jump
        )
    else:
        step = projected.solver.step(terms, t0, t1, y0, args, inner_state, made_jump)
    y1_raw, y_error, dense_info, inner_state, result = step
    # A step to a NaN or infinite state is rejected (its error is infinite), as diffrax
    # rejects it: a large trial step's stages can visit states where a user's forces
    # are not defined (a square root, a logarithm) while the trajectory never does.
    # Once the step is as short as :data:`NONFINITE_STEP_ULPS` allows, the state is not
    # finite however short the step (the model's forces are not finite there): the step
    # is accepted, so that the escape stop (``_controller.EscapeStop``) ends the solve
    # as "nonfinite" instead of spending the step budget.
    finite = jnp.all(jnp.isfinite(y1_raw["q"]))
    dtype = y1_raw["q"].dtype
    shortest = NONFINITE_STEP_ULPS * jnp.finfo(dtype).eps * jnp.maximum(jnp.abs(t1), 1)
    give_up = (t1 - t0) <= shortest
    y_error = jtu.tree_map(
        lambda e: jnp.where(finite, e, jnp.where(give_up, 0, jnp.inf).astype(e.dtype)), y_error
    )
    y1 = project(args, t1, y0, y1_raw)
    hidden = None
    if args.system.explicit_time_dependence():  # decided before tracing
        hidden = hidden_breakaway(args, t0, t1, y0, y1)
    if has_static_excess(args.system):  # decided before tracing
        slopes = _end_slopes(projected.solver, terms, t0, t1, y0, y1_raw, args, dense_info)
        stick = hidden_stick(args, y0, y1, *slopes)
        hidden = stick if hidden is None else hidden | stick
    if hidden is not None:
        hidden = hidden & ~give_up
        y_error = jtu.tree_map(lambda e: jnp.where(hidden, jnp.inf, e).astype(e.dtype), y_error)
    changed = jnp.any(y1["q"] != y1_raw["q"]) | jnp.any(y1["stuck"] != y1_raw["stuck"])
    inner_state = reset_fsal(inner_state, changed)
    acc = projected.monitor.update(acc, t0, t1, y0, y1_raw, y1, args)
    acc, y1_adjusted = projected.monitor.adjust_state(acc, t0, t1, y1, args)
    if y1_adjusted is not y1:  # a monitor that returns its state unchanged costs nothing
        adjusted = jnp.any(y1_adjusted["q"] != y1["q"]) | jnp.any(
            y1_adjusted["stuck"] != y1["stuck"]
        )
        inner_state = invalidate_fsal(inner_state, adjusted)
    return y1_adjusted, y_error, dense_info, (inner_state, acc), result


def _end_slopes(solver, terms, t0, t1, y0, y1, args, dense_info: dict) -> tuple[Array, Array]:
    """``h dq/dt`` at both ends of a step ``y0 -> y1`` (``y1`` before the projection):
    the first and last stages of an explicit Runge-Kutta method that is
    first-same-as-last (Tsit5, Dopri5, Dopri8, Bosh3), else the vector field at both
    ends (two more evaluations: the last stage of Heun's or Ralston's method is a
    predictor, 7 % off the end's slope for Ralston's)."""
    tableau = getattr(solver, "tableau", None)
    if isinstance(solver, diffrax.AbstractERK) and getattr(tableau, "fsal", False):
        k = dense_info["k"]["q"]
        return k[0], k[-1]
    h = t1 - t0
    return h * solver.func(terms, t0, y0, args)["q"], h * solver.func(terms, t1, y1, args)["q"]


def _q_norm(tree: dict) -> Array:
    """RMS norm over the continuous state only (the flags carry no error).

    A batch-size limit of bit-for-bit reproducibility lives here: from 4096 values
    (512 points per batch in the twin solve of the paper's system, 1024 in the nominal
    one) XLA's CPU backend hands this batched reduction to YNNPACK, whose summation
    order differs from its own, so step decisions, and through them results, change in
    the last bits (benchmarks/RESULTS.md, section 0). Writing the sum out instead made
    odd batch sizes disagree (measured), so the default CPU chunks (128 points) stay
    below the limit; the XLA flag
    ``--xla_cpu_experimental_ynn_fusion_type=-LIBRARY_FUSION_TYPE_REDUCE`` removes it.
    """
    return optx.rms_norm(tree["q"])


def step_checks(system) -> dict[str, str]:
    """The checks of ``system``'s solves beyond the error control, as configuration
    entries: decided from the system's structure before tracing, as
    :class:`ProjectedSolver` decides them, and empty where none applies (the paper's
    system and the unforced built-ins with a continuous law).

    - ``step_limit``: where ``system.time_scale()`` is declared (a forcing's period):
      every step at most ``time_scale / STEPS_PER_TIME_SCALE``;
    - ``breakaway_check``: where a force depends on time itself
      (``explicit_time_dependence()``): the static limit of each held mass checked at
      nine times of each step and at the peaks of the parabolas through them;
    - ``stick_check``: where a law has a static excess (``has_static_excess``): a step
      over which a slipping mass's velocity touches the belt's is rejected.

    Part of a Dataset's configuration and of a store's: the results of such a system
    depend on them (a forced Coulomb mass's amplitudes changed by up to 147 % when
    they were added), so a store written without them is refused, not resumed with
    mixed results.
    """
    checks = {}
    if system.time_scale() is not None:
        checks["step_limit"] = f"time_scale/{STEPS_PER_TIME_SCALE}"
    if system.explicit_time_dependence():
        checks["breakaway_check"] = "9 samples per step and their parabolas"
    if has_static_excess(system):
        checks["stick_check"] = "cubic Hermite extremum of w from the end slopes"
    return checks


def status_of(result: diffrax.RESULTS, state: Array) -> Array:
    """The status flag (``STATUS_MEANINGS``) of a solve from its diffrax result and its
    final (or saved) state.

    ``ok``; ``max_steps_reached`` (the step budget ran out); ``nonfinite`` (the state
    became NaN or infinite: :class:`ProjectedSolver` accepts such a step, and
    ``_controller.EscapeStop`` stops the solve); ``escaped`` (``|q| > escape_radius``);
    ``solver_error`` (any other diffrax failure).
    """
    ok = result == diffrax.RESULTS.successful
    max_steps = result == diffrax.RESULTS.max_steps_reached
    event = result == diffrax.RESULTS.event_occurred
    finite = jnp.all(jnp.isfinite(state))
    status = jnp.where(
        ok,
        jnp.where(finite, 0, 2),
        jnp.where(
            max_steps,
            1,
            jnp.where(event, jnp.where(finite, 3, 2), 4),
        ),
    )
    return status.astype(jnp.int8)


class SolveOutput(eqx.Module):
    """Final state, monitor accumulator, status and statistics of one solve.

    ``ys``: the saved states at ``ts`` when the solve was asked for them.
    """

    y: dict
    acc: PyTree[Array]
    status: Array
    num_accepted_steps: Array
    ys: Any = None


def solve_copies(
    q0: Float[Array, "C 2n"],
    args: Args,
    *,
    solver: diffrax.AbstractAdaptiveSolver,
    monitor: AbstractMonitor,
    rtol: ArrayLike,
    atol: ArrayLike,
    max_steps: int,
    ts: Float[Array, " T"] | None = None,
) -> SolveOutput:
    """Integrate ``C`` copies of the regularised system from ``q0`` over ``[0, t_end]``.

    The step-size controller is diffrax's PID controller (integral gains by default) on
    the RMS norm of ``q``, clipped so that a step ends exactly at ``t_window``, and the
    solve stops at the first accepted step to a state not finite or with ``|q| >
    args.escape_radius`` (``_controller.EscapeStop``). Solver failures never raise:
    ``status`` holds the flag of ``STATUS_MEANINGS``.
    """
    dtype = q0.dtype
    n = q0.shape[1] // 2
    t0 = jnp.zeros((), dtype)
    y0 = project_initial(args, t0, {"q": q0, "stuck": jnp.zeros((q0.shape[0], n), dtype)})
    controller = window_controller(args, rtol, atol, _q_norm, dtype)
    saveat = (
        diffrax.SaveAt(t1=True, solver_state=True)
        if ts is None
        else diffrax.SaveAt(ts=ts, solver_state=True)
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        ProjectedSolver(solver, monitor),
        t0=t0,
        t1=jnp.asarray(args.t_end, dtype),
        dt0=None,
        y0=y0,
        args=args,
        saveat=saveat,
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
    )
    _, acc = sol.solver_state
    y_last = jtu.tree_map(lambda a: a[-1], sol.ys)
    return SolveOutput(
        y=y_last,
        acc=acc,
        status=status_of(sol.result, y_last["q"]),
        num_accepted_steps=sol.stats["num_accepted_steps"],
        ys=None if ts is None else sol.ys,
    )
