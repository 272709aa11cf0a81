"""Exact, event-driven integration of ``n`` masses on a belt with dry friction.

Every smooth piece (a *segment*, in which the mode of every mass is fixed, see
:mod:`._system`) is integrated with :func:`scipy.integrate.solve_ivp` (DOP853, tight
tolerances) and terminated by directional events:

* slipping mass: ``w_i = 0`` (``SLIP_POS``: ``w`` decreasing through zero,
  ``SLIP_NEG``: increasing), so the crossing that started a segment cannot re-trigger;
* stuck mass: ``F_i(t, x, v) - F_s,i = 0`` upwards (break ahead of the belt,
  ``SLIP_NEG``) and ``F_i + F_s,i = 0`` downwards (fall behind the belt, ``SLIP_POS``),
  the forces evaluated with the stuck masses at ``v = v0``.

At every switching instant the modes of *all* masses are re-decided from the forces
(so simultaneous events are handled in one place; see ``mode_at_belt_speed``), ``v_i``
of a mass reaching the belt speed is set to ``v0`` exactly, and stuck masses evolve in
closed form, ``x_i = x_i(t_s) + v0 (t - t_s)``.  At break-away the kinetic law applies
at once (Coulomb friction with ``F_s > F_k``: the friction force jumps from ``-F_i`` to
``T(0±, ±1)``).

A terminal event function returns its "inside" value at the segment start, so a
condition that holds exactly there (``w = 0`` right after a break-away or reversal) is
not re-detected and does not hide a short excursion inside the first step.  Because
solve_ivp only compares event signs at step ends, every step is also sampled at interior
points of the dense output; a double crossing found that way is located by Brent's
method and ends the segment.  Non-terminal events ``v_i = 0`` record the extrema of
``x_i`` exactly.  More than ``_MAX_ZERO_SEGMENTS`` zero-length segments in a row raise
(stall guard).  Masses are numbered from **0** everywhere.

Known limit: a slipping mass that reaches the belt speed *tangentially* (``w_i`` touches
0 with ``w_i' = 0`` and does not cross) is not detected, so it slips on where the rule
above would stick it.  Such a grazing start is a point of measure zero and a boundary
between two motions: a Coulomb mass (``m = k = 1``, ``F_s = 1``, ``F_k = 0.5``) started
at rest touches ``v0 = 0.5`` at ``t = pi/2`` with ``|F| = 0.5 < F_s``; this integrator
gives pure slip (amplitude 0.5, the limit from ``v0 > 0.5``), the library sticks it
(0.7071, the limit from ``v0 < 0.5``: 0.7001 at ``v0 = 0.49``, where both agree on the
stick).  Tests avoid such points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from ._convert import resolve_system
from ._system import (
    FREE,
    SLIP_NEG,
    SLIP_POS,
    STICK,
    TOL_W_REL,
    ExactSystem,
    finite_state,
    missed_crossing,
    mode_at_belt_speed,
    scipy_events,
    switch_kind,
    switching_conditions,
)

__all__ = ["ExactSolution", "Segment", "SwitchEvent", "solve_exact"]

_MAX_ZERO_SEGMENTS = 64
#: DOP853's steps per forcing period by default (``solve_exact(max_step=None)``); with
#: 7 interior samples per step a switching condition is looked at 256 times a period.
STEPS_PER_FORCING_PERIOD = 32

Modes = tuple[int, ...]


@dataclass(frozen=True)
class SwitchEvent:
    """A mode switch of one mass.

    Attributes:
        t: Time of the switch.
        mass: Mass index (0-based).
        kind: ``"stick"`` (slip -> stick), ``"reverse"`` (the slip direction reverses
            through ``w = 0``), ``"graze"`` (``w`` touched zero and the mass keeps its
            slip direction), ``"break_ahead"`` (stick -> slip with ``F > F_s``, mass
            faster than the belt), ``"break_behind"`` (stick -> slip with ``F < -F_s``).
        force: Applied force ``F_i`` at the switch.
        mode_before: Mode before the switch.
        mode_after: Mode after the switch.
    """

    t: float
    mass: int
    kind: str
    force: float
    mode_before: int
    mode_after: int


@dataclass(frozen=True)
class Segment:
    """A smooth piece of the trajectory with fixed modes.

    Attributes:
        t_start, t_end: The time interval (``t_end`` a switching instant or the end).
        modes: Mode of every mass during the segment.
        y_start: State at ``t_start`` (after the switch that started the segment).
        y_end: State at ``t_end`` (before the switch that ends it).
        sol: Dense output of solve_ivp (``None`` for a zero-length segment).
        vzero_t: Per mass, the times of the ``v_i = 0`` events inside the segment.
        vzero_x: Per mass, the values of ``x_i`` at those times.
    """

    t_start: float
    t_end: float
    modes: Modes
    y_start: NDArray[np.float64]
    y_end: NDArray[np.float64]
    sol: Any
    vzero_t: tuple[NDArray[np.float64], ...]
    vzero_x: tuple[NDArray[np.float64], ...]

    def evaluate(self, ts: NDArray[np.float64], v0: float) -> NDArray[np.float64]:
        """Exact states at times ``ts`` (shape ``(k,)``) inside the segment, ``(k, 2n)``.

        Stuck masses are evaluated in closed form: ``x_i = x_i(t_s) + v0 (t - t_s)``,
        ``v_i = v0``.
        """
        ts = np.asarray(ts, dtype=float)
        dim = self.y_start.size
        if self.sol is None or ts.size == 0:
            out = np.tile(self.y_start, (ts.size, 1))
        else:
            out = np.asarray(self.sol(ts), dtype=float).T.reshape(ts.size, dim).copy()
        for i, mode in enumerate(self.modes):
            if mode == STICK:
                out[:, 2 * i] = self.y_start[2 * i] + v0 * (ts - self.t_start)
                out[:, 2 * i + 1] = v0
        return out


@dataclass
class ExactSolution:
    """Result of :func:`solve_exact`.

    Attributes:
        params: The system as given to :func:`solve_exact`.
        system: The :class:`ExactSystem` integrated.
        y0: Initial state.
        t_end: Final time.
        segments: Smooth segments in chronological order (they tile ``[0, t_end]``).
        events: Mode switches in chronological order.
        stick_intervals: Per mass, the list of ``(t_start, t_end)`` stick intervals
            (an interval still open at ``t_end`` is closed at ``t_end``).
        initial_modes: Modes chosen at ``t = 0``.
        final_modes: Modes at ``t_end``.
    """

    params: Any
    system: ExactSystem
    y0: NDArray[np.float64]
    t_end: float
    segments: list[Segment]
    events: list[SwitchEvent]
    stick_intervals: tuple[list[tuple[float, float]], ...]
    initial_modes: Modes
    final_modes: Modes
    _starts: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._starts = np.array([s.t_start for s in self.segments], dtype=float)

    @property
    def n_events(self) -> int:
        """Number of mode switches."""
        return len(self.events)

    @property
    def y_final(self) -> NDArray[np.float64]:
        """State at ``t_end``."""
        return self.segments[-1].y_end.copy()

    def sample(self, ts: ArrayLike) -> NDArray[np.float64]:
        """The exact solution at times ``ts`` in ``[0, t_end]`` (flattened, any order),
        shape ``(len(ts), 2n)``; a switching instant is evaluated in the later segment."""
        t_arr = np.asarray(ts, dtype=float).ravel()
        out = np.empty((t_arr.size, self.y0.size), dtype=float)
        if t_arr.size == 0:
            return out
        tol = 1e-12 * max(1.0, abs(self.t_end))
        if np.any(t_arr < -tol) or np.any(t_arr > self.t_end + tol):
            raise ValueError("sample times must lie in [0, t_end]")
        idx = np.clip(np.searchsorted(self._starts, t_arr, side="right") - 1, 0, None)
        for k in np.unique(idx):
            sel = idx == k
            seg = self.segments[int(k)]
            out[sel] = seg.evaluate(np.clip(t_arr[sel], seg.t_start, seg.t_end), self.system.v0)
        return out

    def extrema(self, i: int, t_lo: float, t_hi: float) -> tuple[float, float]:
        """Exact ``(min, max)`` of ``x_i`` (0-based ``i``) over ``[t_lo, t_hi]``, from the
        located ``v_i = 0`` instants, the segment boundaries and the interval ends
        (``x_i`` is C^1, so every interior extremum has ``v_i = 0``)."""
        if not (isinstance(i, int | np.integer) and 0 <= i < self.system.n):
            raise ValueError(f"mass index must be in 0 .. {self.system.n - 1}, got {i!r}")
        if t_hi < t_lo:
            raise ValueError("t_hi must be >= t_lo")
        cand = [self.sample([t_lo, t_hi])[:, 2 * i]]
        for seg in self.segments:
            if seg.t_end < t_lo or seg.t_start > t_hi:
                continue
            tz, xz = seg.vzero_t[i], seg.vzero_x[i]
            cand.append(xz[(tz >= t_lo) & (tz <= t_hi)])
            for tb, yb in ((seg.t_start, seg.y_start), (seg.t_end, seg.y_end)):
                if t_lo <= tb <= t_hi:
                    cand.append(np.array([yb[2 * i]]))
        allc = np.concatenate(cand)
        return float(allc.min()), float(allc.max())

    def modes_at(self, t: float) -> Modes:
        """Modes of the segment containing ``t`` (the later one at a switching instant)."""
        k = int(np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, None))
        return self.segments[k].modes


def _initial_modes(s: ExactSystem, y: NDArray[np.float64]) -> Modes:
    """Modes at ``t = 0``: slip by the sign of ``w_i``; a mass exactly at belt speed
    sticks or breaks away as its applied force dictates."""
    provisional = [FREE if law.static == 0.0 else STICK for law in s.laws]
    for i in range(s.n):
        w = s.v0 - y[2 * i + 1]
        if provisional[i] != FREE and w != 0.0:
            provisional[i] = SLIP_POS if w > 0.0 else SLIP_NEG
    modes = list(provisional)
    for i in range(s.n):
        if provisional[i] == STICK:
            modes[i] = mode_at_belt_speed(s, i, 0.0, y, provisional)
    return tuple(modes)


def _integrate_segment(
    s: ExactSystem, modes: Modes, t: float, y: NDArray, t_end: float, opts: dict[str, Any]
) -> tuple[Segment, bool, list[tuple[int, str]]]:
    """Integrate one segment from ``(t, y)``; returns it, whether a switching condition
    ended it and the ``(mass, tag)`` of the conditions that fired."""
    conds = switching_conditions(s, modes)
    res = solve_ivp(
        s.vector_field(modes),
        (t, t_end),
        y,
        method="DOP853",
        dense_output=True,
        events=scipy_events(conds, modes, t),
        **opts,
    )
    if res.status == -1:
        raise RuntimeError(f"solve_ivp failed at t={t}: {res.message}")
    tol_t = 1e-13 * max(1.0, t_end)
    t_stop = float(res.t[-1])
    terminal = res.status == 1
    fired: list[tuple[int, str]] = []
    if terminal:
        for k, c in enumerate(conds):
            te = np.asarray(res.t_events[k], dtype=float)
            if te.size and abs(te[-1] - t_stop) <= tol_t:
                fired.append((c.mass, c.tag))
    if t_stop > t:
        missed = missed_crossing(conds, res.sol, np.asarray(res.sol.ts, dtype=float), t)
        if missed is not None and missed[0] < t_stop - tol_t:
            t_stop, terminal = missed[0], True
            fired = [(conds[missed[1]].mass, conds[missed[1]].tag)]
    dim = y.size
    if t_stop != float(res.t[-1]):
        y_stop = np.asarray(res.sol(t_stop), dtype=float).reshape(dim).copy()
    else:
        y_stop = np.asarray(res.y[:, -1], dtype=float).copy()
    empty = np.empty(0, dtype=float)
    vz_t, vz_x = [empty] * s.n, [empty] * s.n
    nonterminal = [i for i, mode in enumerate(modes) if mode != STICK]
    for j, i in enumerate(nonterminal):
        te = np.asarray(res.t_events[len(conds) + j], dtype=float)
        xe = np.asarray(res.y_events[len(conds) + j], dtype=float).reshape(-1, dim)[:, 2 * i]
        keep = te <= t_stop
        vz_t[i], vz_x[i] = te[keep].copy(), xe[keep].copy()
    for i, mode in enumerate(modes):  # stuck masses: exact closed form at the segment end
        if mode == STICK:
            y_stop[2 * i] = y[2 * i] + s.v0 * (t_stop - t)
            y_stop[2 * i + 1] = s.v0
    sol = res.sol if t_stop > t else None
    seg = Segment(t, t_stop, modes, y.copy(), y_stop, sol, tuple(vz_t), tuple(vz_x))
    return seg, terminal and t_stop < t_end - tol_t, fired


def _new_modes(
    s: ExactSystem, modes: Modes, t: float, y: NDArray, fired: list[tuple[int, str]]
) -> list[int]:
    """The modes of all masses after a switching instant (``y`` is updated in place:
    a mass reaching the belt speed gets ``v_i = v0`` exactly)."""
    v0 = s.v0
    tol_w = TOL_W_REL * max(1.0, abs(v0))
    new = list(modes)
    tags = dict(fired)
    for i, mode in enumerate(modes):
        if mode == FREE:
            continue
        tag = tags.get(i)
        if tag == "up":
            new[i] = SLIP_NEG
        elif tag == "down":
            new[i] = SLIP_POS
        elif tag == "w" or mode == STICK or abs(v0 - y[2 * i + 1]) <= tol_w:
            # The mass reached the belt speed, or another mass switched while this one
            # sticks (it breaks away if it sits on its force limit with the force moving
            # outwards) or is (numerically) at belt speed.
            y[2 * i + 1] = v0
            new[i] = mode_at_belt_speed(s, i, t, y, modes)
    return new


def solve_exact(
    system: Any,
    y0: ArrayLike | None = None,
    t_end: float = 120.0,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    max_step: float | None = None,
) -> ExactSolution:
    """Integrate the non-smooth model exactly (event-driven mode switching).

    Args:
        system: An :class:`ExactSystem`, a :class:`Params` or a library model
            (``TwoMassBelt``, ``SingleMassBelt``, ``SpringBlockChain``, ``BeltSystem``;
            converted by :func:`exact_system`).
        y0: Initial state ``(x_1, v_1, ..., x_n, v_n)``; ``None``: the default of a
            ``Params`` (:data:`DEFAULT_Y0`) or of a library model (required for an
            :class:`ExactSystem`).  A mass with ``w_i = 0`` exactly at ``t = 0`` starts
            in the mode dictated by its applied force.
        t_end: Final time (> 0).
        rtol, atol: Tolerances of DOP853.
        max_step: Maximum step of DOP853. ``None``: a 32nd of the system's
            :attr:`~ExactSystem.forcing_period` where it has one, else none. A stuck
            mass's steps are not limited by the error control, and a forcing that
            passes the static limit and comes back between the interior samples of a
            step would be missed (a forced Coulomb mass at ``Omega = 20`` with no
            limit: positions 0.66 m off the converged solution).

    Returns:
        The piecewise solution, its switching events and stick intervals.

    Raises:
        RuntimeError: If an integration fails or the switching logic stalls.
    """
    if not t_end > 0.0:
        raise ValueError("t_end must be positive")
    s, default = resolve_system(system)
    if y0 is None:
        if default is None:
            raise ValueError("y0 is required for an ExactSystem")
        y0 = default
    y = finite_state(y0, s.n)
    y_init = y.copy()
    if max_step is None:
        period = s.forcing_period
        max_step = math.inf if period is None else period / STEPS_PER_FORCING_PERIOD
    opts = {"rtol": rtol, "atol": atol, "max_step": max_step}
    tol_t = 1e-13 * max(1.0, t_end)
    modes = initial_modes = _initial_modes(s, y)
    segments: list[Segment] = []
    events: list[SwitchEvent] = []
    sticks: tuple[list[tuple[float, float]], ...] = tuple([] for _ in range(s.n))
    stick_start: list[float | None] = [0.0 if m == STICK else None for m in modes]
    t = 0.0
    zero_run = 0
    while True:
        seg, switched, fired = _integrate_segment(s, modes, t, y, float(t_end), opts)
        segments.append(seg)
        t, y = seg.t_end, seg.y_end.copy()
        if not switched:
            break
        if not fired:
            raise RuntimeError(f"terminal event at t={t} could not be identified")
        zero_run = zero_run + 1 if seg.t_end - seg.t_start <= tol_t else 0
        if zero_run > _MAX_ZERO_SEGMENTS:
            raise RuntimeError(f"mode switching stalled at t={t}")
        new = _new_modes(s, modes, t, y, fired)
        reached = {i for i, tag in fired if tag == "w"}
        forces = None
        for i, (before, after) in enumerate(zip(modes, new, strict=True)):
            if before == FREE:
                continue
            if before != after or i in reached:
                if forces is None:
                    forces = s.force_columns(t, y)
                events.append(
                    SwitchEvent(t, i, switch_kind(before, after), float(forces[i]), before, after)
                )
            if before == STICK and after != STICK:
                start = stick_start[i]
                assert start is not None
                sticks[i].append((start, t))
                stick_start[i] = None
            elif after == STICK and before != STICK:
                y[2 * i + 1] = s.v0
                stick_start[i] = t
        modes = tuple(new)

    for i, start in enumerate(stick_start):
        if start is not None:
            sticks[i].append((start, float(t_end)))
    return ExactSolution(
        params=system,
        system=s,
        y0=y_init,
        t_end=float(t_end),
        segments=segments,
        events=events,
        stick_intervals=sticks,
        initial_modes=initial_modes,
        final_modes=modes,
    )
