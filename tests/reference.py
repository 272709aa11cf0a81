"""Exact, event-driven reference integrator for the two-mass stick-slip belt model.

This module is the independent ground truth for the test suite.  It depends only on
NumPy and SciPy and deliberately shares no code with the (smoothed, JAX based)
package under test.

Model (Awrejcewicz, Dzyubak & Grebogi 2005): two masses ride on a belt moving at
speed ``v0``.  With state ``y = (x1, v1, x2, v2)`` and relative velocities
``w_i = v0 - v_i``::

    m1 x1'' = F1 + T1(w1),    F1 = -(k1 + k2) x1 + k2 x2
    m2 x2'' = F2 + T2(w2),    F2 = k2 (x1 - x2)
    T_i(w)  = T0i sign(w) - a_i w + b_i w**3,
    a_i = 3 T0i / (4 vstar_i),  b_i = T0i / (4 vstar_i**3).

``sign(0)`` is set valued (Filippov / Coulomb friction with static friction ``T0i``):

* a mass with ``w_i = 0`` *sticks* to the belt (``v_i = v0``, zero acceleration, the
  friction force equals ``-F_i``) as long as ``|F_i| <= T0i``;
* it breaks away when ``|F_i| > T0i``, in the direction the spring force pushes
  (``F_i > T0i``: ``v_i > v0``, ``w_i < 0``; ``F_i < -T0i``: ``w_i > 0``);
* a slipping mass reaching ``w_i = 0`` with ``|F_i| > T0i`` passes through (its slip
  direction reverses, no stick);
* ``T0i = 0`` means a frictionless mass (no friction at all, never sticks).

Each mass is in one of the modes ``SLIP_POS`` (``w > 0``), ``SLIP_NEG`` (``w < 0``),
``STICK`` or ``FREE`` (frictionless).  Every smooth piece (a *segment*, in which the
modes of both masses are fixed) is integrated with :func:`scipy.integrate.solve_ivp`
(DOP853, tight tolerances) and terminated by directional events:

* slipping mass: ``w_i = 0`` (``SLIP_POS``: ``w`` decreasing through zero,
  ``SLIP_NEG``: increasing), so the crossing that started a segment cannot re-trigger;
* stuck mass: ``F_i - T0i = 0`` upwards (break ahead of the belt, ``SLIP_NEG``) and
  ``F_i + T0i = 0`` downwards (fall behind the belt, ``SLIP_POS``).

At every switching instant the modes of *both* masses are re-decided from the forces
(so simultaneous events are handled in one place), ``v_i`` of a mass reaching the belt
speed is set to ``v0`` exactly, and stuck masses evolve with ``x_i' = v0``, ``v_i' = 0``.
A terminal event function returns its "inside" value at the segment start, so a
condition that holds exactly there (``w = 0`` right after a breakaway or reversal) is
not re-detected and does not hide a short excursion inside the first step.  Because
solve_ivp only compares event signs at step ends, every step is additionally sampled at
interior points of the dense output; a double crossing found that way is located by
Brent's method and ends the segment.  Non-terminal events ``v_i = 0`` record the
extrema of ``x_i`` exactly.

Indexing convention: masses are numbered **0** (``x1``) and **1** (``x2``) everywhere
(``mass`` fields, ``extrema(i, ...)``, the second axis of per-oscillator arrays).

Public API: :class:`Params`, :func:`solve_exact`, :class:`ExactSolution`,
:class:`Segment`, :class:`SwitchEvent`, :func:`reference_indicators`,
:func:`stick_class`, and the mode constants.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = [
    "DEFAULT_Y0",
    "FREE",
    "MODE_NAMES",
    "SLIP_NEG",
    "SLIP_POS",
    "STICK",
    "ExactSolution",
    "Params",
    "Segment",
    "SwitchEvent",
    "reference_indicators",
    "solve_exact",
    "stick_class",
]

#: Mass slips with ``w = v0 - v > 0`` (belt faster than the mass); friction sign +1.
SLIP_POS: int = 1
#: Mass slips with ``w < 0`` (mass faster than the belt); friction sign -1.
SLIP_NEG: int = -1
#: Mass sticks to the belt: ``v = v0``, ``v' = 0``.
STICK: int = 0
#: Frictionless mass (``T0 = 0``): no friction force, never sticks.
FREE: int = 2
#: Human readable mode names.
MODE_NAMES: dict[int, str] = {
    SLIP_POS: "slip+",
    SLIP_NEG: "slip-",
    STICK: "stick",
    FREE: "free",
}

#: Paper's initial condition ``(x1, v1, x2, v2)``.
DEFAULT_Y0: tuple[float, float, float, float] = (0.01, 0.5, 0.01, 0.5)

# Relative tolerances used to decide modes at switching instants.  Event roots are
# located to ~1e-14 relative accuracy in time, so residuals of ``w`` and of
# ``|F| - T0`` at an event are many orders of magnitude below these thresholds.
_TOL_W_REL = 1e-10
_TOL_F_REL = 1e-9
_MAX_ZERO_SEGMENTS = 64
# Interior samples per solver step used to detect double crossings missed by solve_ivp.
_GUARD_SAMPLES = 7
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class Params:
    """Physical parameters of the two-oscillator belt model (paper defaults).

    Attributes:
        v0: Belt speed.
        T01: Static friction force (maximum of ``|T1|`` at ``w = 0``) of mass 1.
        T02: Static friction force of mass 2.
        m1: Mass 1.
        m2: Mass 2.
        k1: Stiffness of the wall spring (wall -- mass 1).
        k2: Stiffness of the coupling spring (mass 1 -- mass 2).
        vstar1: Characteristic velocity ``v*`` of the friction law of mass 1.
        vstar2: Characteristic velocity ``v*`` of the friction law of mass 2.
    """

    v0: float
    T01: float
    T02: float
    m1: float = 4.0
    m2: float = 3.0
    k1: float = 11.77
    k2: float = 7.85
    vstar1: float = 4.0
    vstar2: float = 3.0

    @property
    def masses(self) -> tuple[float, float]:
        """``(m1, m2)``."""
        return (float(self.m1), float(self.m2))

    @property
    def t0(self) -> tuple[float, float]:
        """Static friction levels ``(T01, T02)``."""
        return (float(self.T01), float(self.T02))

    @property
    def alpha(self) -> tuple[float, float]:
        """Linear friction coefficients ``a_i = 3 T0i / (4 vstar_i)``."""
        return (
            0.75 * float(self.T01) / float(self.vstar1),
            0.75 * float(self.T02) / float(self.vstar2),
        )

    @property
    def beta(self) -> tuple[float, float]:
        """Cubic friction coefficients ``b_i = T0i / (4 vstar_i**3)``."""
        return (
            float(self.T01) / (4.0 * float(self.vstar1) ** 3),
            float(self.T02) / (4.0 * float(self.vstar2) ** 3),
        )

    def spring_forces(self, y: ArrayLike) -> NDArray[np.float64]:
        """Spring forces ``(F1, F2)`` for a state ``y = (x1, v1, x2, v2)``.

        ``y`` may have shape ``(4,)`` or ``(n, 4)``; the result has shape ``(2,)`` or
        ``(n, 2)``.
        """
        arr = np.asarray(y, dtype=float)
        x1 = arr[..., 0]
        x2 = arr[..., 2]
        f1 = -(self.k1 + self.k2) * x1 + self.k2 * x2
        f2 = self.k2 * (x1 - x2)
        return np.stack([f1, f2], axis=-1)

    def friction(self, i: int, w: ArrayLike, sign: ArrayLike) -> NDArray[np.float64]:
        """Kinetic friction ``T_i(w) = T0i sign - a_i w + b_i w**3`` with a given sign."""
        _check_mass(i)
        w_arr = np.asarray(w, dtype=float)
        return (
            self.t0[i] * np.asarray(sign, dtype=float)
            - self.alpha[i] * w_arr
            + (self.beta[i] * w_arr**3)
        )


@dataclass(frozen=True)
class SwitchEvent:
    """A mode switch of one mass.

    Attributes:
        t: Time of the switch.
        mass: Mass index (0 for ``x1``, 1 for ``x2``).
        kind: ``"stick"`` (slip -> stick), ``"reverse"`` (slip direction reverses
            through ``w = 0`` without sticking), ``"graze"`` (``w`` touched zero and
            the mass keeps its slip direction), ``"break_ahead"`` (stick -> slip with
            ``F > T0``, mass faster than belt), ``"break_behind"`` (stick -> slip with
            ``F < -T0``).
        force: Spring force ``F_i`` at the switch.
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
        t_start: Start time.
        t_end: End time (a switching instant or the final time).
        modes: Modes ``(mode of mass 0, mode of mass 1)`` during the segment.
        y_start: State at ``t_start`` (after the switch that started the segment).
        y_end: State at ``t_end`` (before the switch that ends it).
        sol: Dense output of :func:`scipy.integrate.solve_ivp` on the segment
            (``None`` for a zero-length segment).
        vzero_t: Times of the ``v_i = 0`` events inside the segment, per mass.
        vzero_x: Values of ``x_i`` at those times, per mass.
    """

    t_start: float
    t_end: float
    modes: tuple[int, int]
    y_start: NDArray[np.float64]
    y_end: NDArray[np.float64]
    sol: Any
    vzero_t: tuple[NDArray[np.float64], NDArray[np.float64]]
    vzero_x: tuple[NDArray[np.float64], NDArray[np.float64]]

    def evaluate(self, ts: NDArray[np.float64], v0: float) -> NDArray[np.float64]:
        """Exact state at times ``ts`` (shape ``(n,)``) inside the segment, shape ``(n, 4)``.

        Stuck masses are evaluated in closed form: ``x_i = x_i(t_s) + v0 (t - t_s)``,
        ``v_i = v0``.
        """
        ts = np.asarray(ts, dtype=float)
        if self.sol is None or ts.size == 0:
            out = np.tile(self.y_start, (ts.size, 1))
        else:
            out = np.asarray(self.sol(ts), dtype=float).T.reshape(ts.size, 4).copy()
        for i, mode in enumerate(self.modes):
            if mode == STICK:
                out[:, 2 * i] = self.y_start[2 * i] + v0 * (ts - self.t_start)
                out[:, 2 * i + 1] = v0
        return out


@dataclass
class ExactSolution:
    """Result of :func:`solve_exact`.

    Attributes:
        params: Model parameters.
        y0: Initial state.
        t_end: Final time.
        segments: Smooth segments in chronological order (they tile ``[0, t_end]``).
        events: Mode switches in chronological order.
        stick_intervals: Per mass, the list of ``(t_start, t_end)`` stick intervals
            (an interval still open at ``t_end`` is closed at ``t_end``).
        initial_modes: Modes chosen at ``t = 0``.
        final_modes: Modes at ``t_end``.
    """

    params: Params
    y0: NDArray[np.float64]
    t_end: float
    segments: list[Segment]
    events: list[SwitchEvent]
    stick_intervals: tuple[list[tuple[float, float]], list[tuple[float, float]]]
    initial_modes: tuple[int, int]
    final_modes: tuple[int, int]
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
        """Evaluate the exact solution at arbitrary times.

        Args:
            ts: Times in ``[0, t_end]`` (any shape is flattened; any order).

        Returns:
            Array of shape ``(len(ts), 4)`` with columns ``(x1, v1, x2, v2)``.  A time
            exactly at a switching instant is evaluated in the later segment.
        """
        t_arr = np.asarray(ts, dtype=float).ravel()
        out = np.empty((t_arr.size, 4), dtype=float)
        if t_arr.size == 0:
            return out
        tol = 1e-12 * max(1.0, abs(self.t_end))
        if np.any(t_arr < -tol) or np.any(t_arr > self.t_end + tol):
            raise ValueError("sample times must lie in [0, t_end]")
        idx = np.clip(np.searchsorted(self._starts, t_arr, side="right") - 1, 0, None)
        for k in np.unique(idx):
            sel = idx == k
            seg = self.segments[int(k)]
            tk = np.clip(t_arr[sel], seg.t_start, seg.t_end)
            out[sel] = seg.evaluate(tk, self.params.v0)
        return out

    def extrema(self, i: int, t_lo: float, t_hi: float) -> tuple[float, float]:
        """Exact ``(min, max)`` of ``x_i`` over ``[t_lo, t_hi]``.

        Uses the located ``v_i = 0`` instants, the segment boundaries and the interval
        end points (``x_i`` is C^1, so every interior extremum has ``v_i = 0``).

        Args:
            i: Mass index, 0 for ``x1`` and 1 for ``x2``.
            t_lo: Lower end of the time interval.
            t_hi: Upper end of the time interval.
        """
        _check_mass(i)
        if t_hi < t_lo:
            raise ValueError("t_hi must be >= t_lo")
        cand = [self.sample([t_lo, t_hi])[:, 2 * i]]
        for seg in self.segments:
            if seg.t_end < t_lo or seg.t_start > t_hi:
                continue
            tz, xz = seg.vzero_t[i], seg.vzero_x[i]
            keep = (tz >= t_lo) & (tz <= t_hi)
            cand.append(xz[keep])
            for tb, yb in ((seg.t_start, seg.y_start), (seg.t_end, seg.y_end)):
                if t_lo <= tb <= t_hi:
                    cand.append(np.array([yb[2 * i]]))
        allc = np.concatenate(cand)
        return float(allc.min()), float(allc.max())

    def modes_at(self, t: float) -> tuple[int, int]:
        """Modes of the segment containing ``t`` (the later one at a switching instant)."""
        k = int(np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, None))
        return self.segments[k].modes


def _check_mass(i: int) -> None:
    if i not in (0, 1):
        raise ValueError(f"mass index must be 0 (x1) or 1 (x2), got {i!r}")


def _force_and_rate(p: Params, i: int, y: NDArray[np.float64]) -> tuple[float, float]:
    """Spring force on mass ``i`` and its time derivative assuming ``v_i = v0``."""
    x1, v1, x2, v2 = (float(c) for c in y)
    if i == 0:
        v1 = p.v0
        return (-(p.k1 + p.k2) * x1 + p.k2 * x2, -(p.k1 + p.k2) * v1 + p.k2 * v2)
    v2 = p.v0
    return (p.k2 * (x1 - x2), p.k2 * (v1 - v2))


def _mode_at_belt_speed(p: Params, i: int, y: NDArray[np.float64]) -> int:
    """Mode of mass ``i`` (with friction) when ``w_i = 0``, decided from the spring force.

    Stick if ``|F_i| <= T0i``; otherwise slip in the direction of ``F_i``.  On the
    boundary ``|F_i| = T0i`` (within a tiny tolerance) the sign of ``dF_i/dt`` decides.
    """
    t0 = p.t0[i]
    f, df = _force_and_rate(p, i, y)
    tol = _TOL_F_REL * max(1.0, t0)
    if f > t0 + tol:
        return SLIP_NEG
    if f < -t0 - tol:
        return SLIP_POS
    if f >= t0 - tol and df > 0.0:
        return SLIP_NEG
    if f <= -t0 + tol and df < 0.0:
        return SLIP_POS
    return STICK


def _make_rhs(p: Params, modes: tuple[int, int]) -> Callable[[float, NDArray], NDArray]:
    """Right-hand side of the smooth vector field for fixed modes."""
    v0 = float(p.v0)
    k1, k2 = float(p.k1), float(p.k2)
    m1, m2 = p.masses
    t01, t02 = p.t0
    a1, a2 = p.alpha
    b1, b2 = p.beta
    mode1, mode2 = modes

    def rhs(_t: float, y: NDArray) -> NDArray:
        x1, v1, x2, v2 = y[0], y[1], y[2], y[3]
        f1 = -(k1 + k2) * x1 + k2 * x2
        f2 = k2 * (x1 - x2)
        if mode1 == STICK:
            dx1, dv1 = v0, 0.0
        elif mode1 == FREE:
            dx1, dv1 = v1, f1 / m1
        else:
            w = v0 - v1
            dx1, dv1 = v1, (f1 + t01 * mode1 - a1 * w + b1 * w * w * w) / m1
        if mode2 == STICK:
            dx2, dv2 = v0, 0.0
        elif mode2 == FREE:
            dx2, dv2 = v2, f2 / m2
        else:
            w = v0 - v2
            dx2, dv2 = v2, (f2 + t02 * mode2 - a2 * w + b2 * w * w * w) / m2
        return np.array([dx1, dv1, dx2, dv2])

    return rhs


@dataclass(frozen=True)
class _Switching:
    """A terminal switching condition of one mass for the current segment.

    ``g`` is vectorised over states of shape ``(4,)`` or ``(4, n)``.  Inside the segment
    ``side * g > 0`` holds; the segment ends when ``g`` crosses zero towards the other
    side.  ``tol`` is the size of a wrong-side excursion that counts as a missed event.
    """

    mass: int
    tag: str
    side: float
    g: Callable[[NDArray], Any]
    tol: float


def _attach(fun: Callable[[float, NDArray], Any], terminal: bool, direction: float) -> Any:
    fun.terminal = terminal  # type: ignore[attr-defined]
    fun.direction = direction  # type: ignore[attr-defined]
    return fun


def _switching_conditions(p: Params, modes: tuple[int, int]) -> list[_Switching]:
    """Terminal switching conditions for fixed modes.

    Tags: ``"w"`` (slipping mass reaches the belt speed; ``SLIP_POS``: ``w`` decreasing
    through zero, ``SLIP_NEG``: increasing), ``"up"`` / ``"down"`` (stuck mass:
    ``F = T0`` upwards / ``F = -T0`` downwards).
    """
    v0 = float(p.v0)
    k1, k2 = float(p.k1), float(p.k2)
    tol_w = _TOL_W_REL * max(1.0, abs(v0))
    out: list[_Switching] = []
    for i, mode in enumerate(modes):
        iv = 2 * i + 1
        t0 = p.t0[i]
        tol_f = _TOL_F_REL * max(1.0, t0)
        if mode in (SLIP_POS, SLIP_NEG):
            out.append(_Switching(i, "w", float(mode), lambda y, iv=iv: v0 - y[iv], tol_w))
        elif mode == STICK:
            if i == 0:

                def force(y: NDArray) -> Any:
                    return -(k1 + k2) * y[0] + k2 * y[2]

            else:

                def force(y: NDArray) -> Any:
                    return k2 * (y[0] - y[2])

            out.append(_Switching(i, "up", -1.0, lambda y, f=force, c=t0: f(y) - c, tol_f))
            out.append(_Switching(i, "down", 1.0, lambda y, f=force, c=t0: f(y) + c, tol_f))
    return out


def _scipy_events(conds: list[_Switching], modes: tuple[int, int], t_seg0: float) -> list[Any]:
    """solve_ivp event callables: the terminal conditions, then non-terminal ``v_i = 0``.

    A terminal event function returns its inside value ``side`` at the segment start
    ``t_seg0``: a switching condition that holds exactly at the start (e.g. ``w = 0``
    right after a breakaway or a reversal) is then neither re-detected there nor hides
    a genuine crossing inside the first step.
    """
    evs: list[Any] = []
    for c in conds:

        def ev(t: float, y: NDArray, c: _Switching = c) -> float:
            return c.side if t <= t_seg0 else float(c.g(y))

        evs.append(_attach(ev, True, -c.side))
    for i, mode in enumerate(modes):
        if mode != STICK:
            evs.append(_attach(lambda _t, y, iv=2 * i + 1: y[iv], False, 0.0))
    return evs


def _missed_crossing(
    conds: list[_Switching], sol: Any, step_ts: NDArray[np.float64], t_seg0: float
) -> tuple[float, int] | None:
    """Earliest crossing that the step-end sign test of solve_ivp missed, if any.

    Each step is sampled at interior points; a condition found beyond its tolerance on
    the wrong side signals a double zero crossing inside one step.  Returns the
    crossing time (located by Brent's method on the dense output) and the condition
    index, or ``None``.
    """
    if step_ts.size < 2 or not conds:
        return None
    frac = np.linspace(0.0, 1.0, _GUARD_SAMPLES + 2)[1:]
    ts = (step_ts[:-1, None] + np.diff(step_ts)[:, None] * frac[None, :]).ravel()
    ys = np.asarray(sol(ts), dtype=float)
    best: tuple[float, int] | None = None
    for k, c in enumerate(conds):
        h = c.side * np.asarray(c.g(ys), dtype=float)
        bad = np.nonzero(h < -c.tol)[0]
        if bad.size == 0:
            continue
        jb = int(bad[0])
        good = np.nonzero(h[:jb] >= 0.0)[0]
        ta = float(ts[good[-1]]) if good.size else t_seg0
        tb = float(ts[jb])

        def hfun(t: float, c: _Switching = c) -> float:
            return 1.0 if t <= t_seg0 else c.side * float(c.g(np.asarray(sol(t))))

        root = float(brentq(hfun, ta, tb, xtol=4 * _EPS, rtol=4 * _EPS))
        if best is None or root < best[0]:
            best = (root, k)
    return best


def _switch_kind(before: int, after: int) -> str:
    if before == STICK:
        return "break_ahead" if after == SLIP_NEG else "break_behind"
    if after == STICK:
        return "stick"
    if after != before:
        return "reverse"
    return "graze"


def solve_exact(
    params: Params,
    y0: Sequence[float] = DEFAULT_Y0,
    t_end: float = 120.0,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    max_step: float = math.inf,
) -> ExactSolution:
    """Integrate the non-smooth model exactly (event-driven mode switching).

    Args:
        params: Model parameters.
        y0: Initial state ``(x1, v1, x2, v2)``.  A mass with ``w_i = 0`` exactly at
            ``t = 0`` starts in the mode dictated by its spring force (stick if
            ``|F_i| <= T0i``, otherwise slip in the direction of ``F_i``).
        t_end: Final time (> 0).
        rtol: Relative tolerance of DOP853.
        atol: Absolute tolerance of DOP853.
        max_step: Maximum step of DOP853.  Not needed for correctness (double zero
            crossings inside a step are caught by interior sampling), but available
            for convergence studies.

    Returns:
        The piecewise solution, its switching events and stick intervals.

    Raises:
        RuntimeError: If an integration fails or the switching logic stalls.
    """
    if not t_end > 0.0:
        raise ValueError("t_end must be positive")
    p = params
    v0 = float(p.v0)
    y = np.array(y0, dtype=float).reshape(4).copy()
    tol_w = _TOL_W_REL * max(1.0, abs(v0))
    tol_t = 1e-13 * max(1.0, t_end)

    modes_l: list[int] = []
    for i in range(2):
        if p.t0[i] == 0.0:
            modes_l.append(FREE)
        elif v0 - y[2 * i + 1] > 0.0:
            modes_l.append(SLIP_POS)
        elif v0 - y[2 * i + 1] < 0.0:
            modes_l.append(SLIP_NEG)
        else:
            modes_l.append(_mode_at_belt_speed(p, i, y))
    modes: tuple[int, int] = (modes_l[0], modes_l[1])
    initial_modes = modes

    segments: list[Segment] = []
    events: list[SwitchEvent] = []
    sticks: tuple[list[tuple[float, float]], list[tuple[float, float]]] = ([], [])
    stick_start: list[float | None] = [0.0 if m == STICK else None for m in modes]
    t = 0.0
    zero_run = 0
    empty = np.empty(0, dtype=float)

    while True:
        rhs = _make_rhs(p, modes)
        conds = _switching_conditions(p, modes)
        res = solve_ivp(
            rhs,
            (t, t_end),
            y,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            dense_output=True,
            events=_scipy_events(conds, modes, t),
            max_step=max_step,
        )
        if res.status == -1:
            raise RuntimeError(f"solve_ivp failed at t={t}: {res.message}")
        t_stop = float(res.t[-1])
        terminal = res.status == 1
        fired: list[tuple[int, str]] = []
        if terminal:
            for k, c in enumerate(conds):
                te = np.asarray(res.t_events[k], dtype=float)
                if te.size and abs(te[-1] - t_stop) <= tol_t:
                    fired.append((c.mass, c.tag))
        if t_stop > t:
            missed = _missed_crossing(conds, res.sol, np.asarray(res.sol.ts, dtype=float), t)
            if missed is not None and missed[0] < t_stop - tol_t:
                t_stop = missed[0]
                terminal = True
                fired = [(conds[missed[1]].mass, conds[missed[1]].tag)]
        y_stop = (
            np.asarray(res.sol(t_stop), dtype=float).reshape(4).copy()
            if t_stop != float(res.t[-1])
            else np.asarray(res.y[:, -1], dtype=float).copy()
        )
        vz_t: list[NDArray[np.float64]] = [empty, empty]
        vz_x: list[NDArray[np.float64]] = [empty, empty]
        nonterminal = [i for i, mode in enumerate(modes) if mode != STICK]
        for j, i in enumerate(nonterminal):
            te = np.asarray(res.t_events[len(conds) + j], dtype=float)
            xe = np.asarray(res.y_events[len(conds) + j], dtype=float).reshape(-1, 4)[:, 2 * i]
            keep = te <= t_stop
            vz_t[i], vz_x[i] = te[keep].copy(), xe[keep].copy()
        for i in range(2):  # stuck masses: exact closed form at the segment end
            if modes[i] == STICK:
                y_stop[2 * i] = y[2 * i] + v0 * (t_stop - t)
                y_stop[2 * i + 1] = v0
        segments.append(
            Segment(
                t_start=t,
                t_end=t_stop,
                modes=modes,
                y_start=y.copy(),
                y_end=y_stop.copy(),
                sol=res.sol if t_stop > t else None,
                vzero_t=(vz_t[0], vz_t[1]),
                vzero_x=(vz_x[0], vz_x[1]),
            )
        )
        t = t_stop
        y = y_stop
        if not terminal or t >= t_end - tol_t:
            break
        if not fired:
            raise RuntimeError(f"terminal event at t={t} could not be identified")

        zero_run = zero_run + 1 if t_stop - segments[-1].t_start <= tol_t else 0
        if zero_run > _MAX_ZERO_SEGMENTS:
            raise RuntimeError(f"mode switching stalled at t={t}")

        # Decide the new modes of both masses at this switching instant.
        new_modes = list(modes)
        fired_mass = {i: tag for i, tag in fired}
        for i in range(2):
            mode = modes[i]
            if mode == FREE:
                continue
            tag = fired_mass.get(i)
            if tag == "w":
                y[2 * i + 1] = v0
                new_modes[i] = _mode_at_belt_speed(p, i, y)
            elif tag == "up":
                new_modes[i] = SLIP_NEG
            elif tag == "down":
                new_modes[i] = SLIP_POS
            elif mode == STICK:
                # Another mass switched; a stuck mass sitting on its force limit with the
                # force moving outwards breaks away now.
                new_modes[i] = _mode_at_belt_speed(p, i, y)
            elif abs(v0 - y[2 * i + 1]) <= tol_w:
                # Another mass switched while this one is (numerically) at belt speed.
                y[2 * i + 1] = v0
                new_modes[i] = _mode_at_belt_speed(p, i, y)
        for i in range(2):
            before, after = modes[i], new_modes[i]
            if modes[i] == FREE:
                continue
            changed = before != after
            if changed or fired_mass.get(i) == "w":
                force = float(p.spring_forces(y)[i])
                events.append(SwitchEvent(t, i, _switch_kind(before, after), force, before, after))
            if before == STICK and after != STICK:
                start = stick_start[i]
                assert start is not None
                sticks[i].append((start, t))
                stick_start[i] = None
            elif after == STICK and before != STICK:
                y[2 * i + 1] = v0
                stick_start[i] = t
        modes = (new_modes[0], new_modes[1])

    for i in range(2):
        start = stick_start[i]
        if start is not None:
            sticks[i].append((start, float(t_end)))
    return ExactSolution(
        params=p,
        y0=np.array(y0, dtype=float).reshape(4),
        t_end=float(t_end),
        segments=segments,
        events=events,
        stick_intervals=sticks,
        initial_modes=initial_modes,
        final_modes=modes,
    )


def stick_class(max_stick_time: float, has_stick: bool) -> int:
    """Stick class of the paper's Figures 5/6.

    Returns:
        0 = no stick (slip-slip), 1 = max < 0.5, 2 = 0.5 <= max < 2,
        3 = 2 <= max < 5, 4 = max >= 5.
    """
    if not has_stick:
        return 0
    if max_stick_time < 0.5:
        return 1
    if max_stick_time < 2.0:
        return 2
    if max_stick_time < 5.0:
        return 3
    return 4


def _clip_intervals(
    intervals: Sequence[tuple[float, float]], t_lo: float, t_hi: float
) -> list[tuple[float, float]]:
    out = []
    for a, b in intervals:
        lo, hi = max(a, t_lo), min(b, t_hi)
        if hi > lo:
            out.append((lo, hi))
    return out


def reference_indicators(
    params: Params,
    *,
    y0: Sequence[float] = DEFAULT_Y0,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    alpha: float = 1.0 / 3.0,
    delta: float = 0.1,
    perturbation: float = 0.005,
    dt_sample: float = 1e-3,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> dict[str, Any]:
    """Exact versions of the paper's chaos and stick-slip indicators.

    * ``A_i = (max x_i - min x_i) / 2`` over the window ``[t_transient, t_end]``
      (exact extrema) of the nominal trajectory.
    * Twin trajectory from ``y0`` with positions shifted by ``perturbation * A_i``
      (velocities unchanged); ``D_i = max |x_i - x~_i| / A_i`` over a uniform grid of
      step ``dt_sample`` covering the window; ``chaotic_i = D_i > alpha``.
    * Stick intervals of the nominal trajectory clipped to the window.

    Returns:
        A dict with (per-oscillator arrays have shape ``(2,)``, index 0 = ``x1``):

        ``A``, ``D``, ``max_abs_diff`` (``max |x_i - x~_i|``), ``x_min``, ``x_max``,
        ``chaotic`` (bool), ``hyperchaotic`` (bool scalar), ``max_stick_time``,
        ``stick_count`` (int), ``stick_fraction``, ``stick_class`` (int),
        ``brief_stick`` (bool), ``stick_intervals`` (raw nominal intervals over
        ``[0, t_end]``, one list per mass), ``stick_intervals_window`` (clipped),
        ``twin_stick_intervals``, ``n_events`` / ``n_events_twin`` (number of switches),
        ``n_segments``, ``window`` and ``params``.  If ``A_i == 0``, ``D_i`` is 0 when
        the twin coincides and ``inf`` otherwise.
    """
    if not 0.0 <= t_transient < t_end:
        raise ValueError("need 0 <= t_transient < t_end")
    nominal = solve_exact(params, y0, t_end, rtol=rtol, atol=atol)
    ext = [nominal.extrema(i, t_transient, t_end) for i in range(2)]
    x_min = np.array([e[0] for e in ext])
    x_max = np.array([e[1] for e in ext])
    amp = 0.5 * (x_max - x_min)

    y_twin = np.array(y0, dtype=float).reshape(4).copy()
    y_twin[0] += perturbation * amp[0]
    y_twin[2] += perturbation * amp[1]
    twin = solve_exact(params, y_twin, t_end, rtol=rtol, atol=atol)

    n = max(1, round((t_end - t_transient) / dt_sample))
    ts = np.linspace(t_transient, t_end, n + 1)
    ya = nominal.sample(ts)
    yb = twin.sample(ts)
    max_diff = np.array([np.max(np.abs(ya[:, 2 * i] - yb[:, 2 * i])) for i in range(2)])
    div = np.empty(2)
    for i in range(2):
        if amp[i] > 0.0:
            div[i] = max_diff[i] / amp[i]
        else:
            div[i] = 0.0 if max_diff[i] == 0.0 else math.inf
    chaotic = div > alpha

    window = t_end - t_transient
    clipped = [_clip_intervals(nominal.stick_intervals[i], t_transient, t_end) for i in range(2)]
    lengths = [np.array([b - a for a, b in c], dtype=float) for c in clipped]
    max_stick = np.array([ln.max() if ln.size else 0.0 for ln in lengths])
    count = np.array([ln.size for ln in lengths], dtype=int)
    fraction = np.array([ln.sum() / window for ln in lengths])
    classes = np.array([stick_class(max_stick[i], count[i] > 0) for i in range(2)], dtype=int)
    brief = params.v0 * max_stick > delta * amp

    return {
        "A": amp,
        "D": div,
        "max_abs_diff": max_diff,
        "x_min": x_min,
        "x_max": x_max,
        "chaotic": chaotic,
        "hyperchaotic": bool(chaotic.all()),
        "max_stick_time": max_stick,
        "stick_count": count,
        "stick_fraction": fraction,
        "stick_class": classes,
        "brief_stick": brief,
        "stick_intervals": [list(nominal.stick_intervals[i]) for i in range(2)],
        "stick_intervals_window": clipped,
        "twin_stick_intervals": [list(twin.stick_intervals[i]) for i in range(2)],
        "n_events": nominal.n_events,
        "n_events_twin": twin.n_events,
        "n_segments": len(nominal.segments),
        "window": (float(t_transient), float(t_end)),
        "params": params,
    }
