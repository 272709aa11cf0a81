"""The reference model: ``n`` masses on a belt, its vector field and switching functions.

State ``y = (x_1, v_1, ..., x_n, v_n)`` (interleaved), relative velocities
``w_i = v0 - v_i``::

    m_i x_i'' = F_i(t, x, v) + T_i(w_i),     F = -K x - C v + f(t, x, v)

with a stiffness matrix ``K`` (n x n), a damping matrix ``C`` (n x n), an optional
extra smooth force ``f`` and one friction law per mass (:mod:`._laws`).  In a
*segment* every mass has a fixed mode:

* ``SLIP_POS`` (``w > 0``) / ``SLIP_NEG`` (``w < 0``): ``m_i v_i' = F_i + T_i(w_i, ±1)``;
* ``STICK``: ``v_i = v0``, ``v_i' = 0`` (the friction force equals ``-F_i``);
* ``FREE`` (``F_s,i = 0``): ``m_i v_i' = F_i``, no friction at all.

The segment ends at a *switching condition* (:func:`switching_conditions`): a slipping
mass reaching ``w_i = 0``, or the applied force on a stuck mass reaching ``±F_s,i``.
The modes after a switch are decided by :func:`mode_at_belt_speed`.  Everything here is
plain NumPy / Python floats and shares no code with the library.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ._laws import FrictionLaw, Frictionless

__all__ = [
    "FREE",
    "MODE_NAMES",
    "SLIP_NEG",
    "SLIP_POS",
    "STICK",
    "ExactSystem",
    "finite_state",
    "missed_crossing",
    "mode_at_belt_speed",
    "scipy_events",
    "switch_kind",
    "switching_conditions",
]

#: Mass slips with ``w = v0 - v > 0`` (belt faster than the mass); friction sign +1.
SLIP_POS: int = 1
#: Mass slips with ``w < 0`` (mass faster than the belt); friction sign -1.
SLIP_NEG: int = -1
#: Mass sticks to the belt: ``v = v0``, ``v' = 0``.
STICK: int = 0
#: Frictionless mass (``F_s = 0``): no friction force, never sticks.
FREE: int = 2
#: Human readable mode names.
MODE_NAMES: dict[int, str] = {SLIP_POS: "slip+", SLIP_NEG: "slip-", STICK: "stick", FREE: "free"}

# Relative tolerances used to decide modes at switching instants.  Event roots are
# located to ~1e-14 relative accuracy in time, so residuals of ``w`` and of
# ``|F| - F_s`` at an event are many orders of magnitude below these thresholds.
TOL_W_REL = 1e-10
TOL_F_REL = 1e-9
# Interior samples per solver step used to detect double crossings missed by solve_ivp.
_GUARD_SAMPLES = 7
_EPS = float(np.finfo(float).eps)
#: Up to this many masses the vector field is evaluated with Python floats (faster than
#: NumPy on tiny arrays); above it, with vectorised NumPy.
_SCALAR_MAX_N = 12

Modes = tuple[int, ...]
Extra = Callable[[Any, NDArray[np.float64], NDArray[np.float64]], ArrayLike]


@dataclass(frozen=True)
class _SumForces:
    parts: tuple[Extra, ...]

    def __call__(self, t: Any, x: NDArray[np.float64], v: NDArray[np.float64]) -> Any:
        total: Any = 0.0
        for part in self.parts:
            total = total + np.asarray(part(t, x, v), dtype=float)
        return total


@dataclass(frozen=True, eq=False)
class ExactSystem:
    """``n`` masses on a belt moving at ``v0`` (the reference's model, see the module).

    Immutable (its arrays are read-only); compared by identity.

    Attributes:
        v0: Belt velocity.
        masses: Masses ``m_i > 0``, shape ``(n,)``.
        stiffness: Stiffness matrix ``K``, shape ``(n, n)``.
        damping: Damping matrix ``C``, shape ``(n, n)`` (``None``: zeros).
        laws: One friction law for every mass, or a sequence of ``n`` laws (entries
            ``None`` are frictionless); ``None``: every mass frictionless.
        extra: Optional extra smooth force ``f(t, x, v)``, or a sequence of them (summed).
            It is called with ``x, v`` of shape ``(n,)`` and a float ``t``, or with
            ``x, v`` of shape ``(n, k)`` and ``t`` of shape ``(k,)`` (the interior
            samples of a step), and must return an array broadcastable to ``x``'s shape.
            One with a ``period`` attribute [s] (a forcing's) limits ``solve_exact``'s
            steps (:attr:`forcing_period`).
    """

    v0: float
    masses: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64] | None = None
    laws: Any = None
    extra: Any = None

    def __post_init__(self) -> None:
        m = np.atleast_1d(np.asarray(self.masses, dtype=float)).copy()
        n = m.size
        if m.ndim != 1 or n < 1 or not np.all(np.isfinite(m) & (m > 0.0)):
            raise ValueError(f"`masses` must be n > 0 finite positive numbers, got {m!r}")
        K = np.array(self.stiffness, dtype=float)
        C = np.zeros((n, n)) if self.damping is None else np.array(self.damping, dtype=float)
        if K.shape != (n, n) or C.shape != (n, n):
            raise ValueError(f"`stiffness` and `damping` must be {n} x {n} matrices")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(C)) and np.isfinite(self.v0)):
            raise ValueError("`v0`, `stiffness` and `damping` must be finite")
        laws = self.laws
        if laws is None or isinstance(laws, FrictionLaw):
            laws = (laws,) * n
        laws = tuple(Frictionless() if law is None else law for law in laws)
        if len(laws) != n or not all(isinstance(law, FrictionLaw) for law in laws):
            raise TypeError(f"`laws` must be one FrictionLaw or {n} of them, got {self.laws!r}")
        extra = self.extra
        if extra is not None and not callable(extra):
            extra = None if len(extra) == 0 else _SumForces(tuple(extra))
        for arr in (m, K, C):
            arr.setflags(write=False)
        object.__setattr__(self, "v0", float(self.v0))
        object.__setattr__(self, "masses", m)
        object.__setattr__(self, "stiffness", K)
        object.__setattr__(self, "damping", C)
        object.__setattr__(self, "laws", laws)
        object.__setattr__(self, "extra", extra)

    @property
    def n(self) -> int:
        """Number of masses."""
        return int(self.masses.size)

    @property
    def forcing_period(self) -> float | None:
        """The shortest ``period`` [s] of the extra forces that declare one (a harmonic
        force's ``2 pi / Omega``), or ``None``."""
        extra = self.extra
        parts = extra.parts if isinstance(extra, _SumForces) else (extra,)
        periods = [float(p.period) for p in parts if getattr(p, "period", None) is not None]
        return min(periods) if periods else None

    @property
    def static_limits(self) -> NDArray[np.float64]:
        """Static friction limits ``F_s,i``, shape ``(n,)``."""
        return np.array([float(law.static) for law in self.laws])

    def force_columns(self, t: Any, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Applied forces ``F(t, x, v)`` for states as columns: ``y`` of shape ``(2n,)``
        or ``(2n, k)`` (``t`` a float or shape ``(k,)``), result ``(n,)`` or ``(n, k)``."""
        x, v = y[0::2], y[1::2]
        f = -(self.stiffness @ x) - self.damping @ v
        if self.extra is not None:
            f = f + np.broadcast_to(np.asarray(self.extra(t, x, v), dtype=float), f.shape)
        return f

    def applied_forces(self, y: ArrayLike, t: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Applied forces for states ``y`` of shape ``(2n,)`` or ``(k, 2n)`` (rows)."""
        arr = np.asarray(y, dtype=float)
        if arr.ndim == 1:
            return self.force_columns(float(np.asarray(t)), arr)
        ts = np.broadcast_to(np.asarray(t, dtype=float), arr.shape[:1])
        return self.force_columns(ts, arr.T).T

    def friction(self, i: int, w: ArrayLike, sign: ArrayLike) -> Any:
        """Kinetic friction ``T_i(w, s)`` of mass ``i`` (0-based) with a given sign."""
        return self.laws[i].kinetic(np.asarray(w, dtype=float), np.asarray(sign, dtype=float))

    def vector_field(self, modes: Sequence[int]) -> Callable[[float, NDArray], NDArray]:
        """Right-hand side ``y' = rhs(t, y)`` of the smooth field for fixed ``modes``."""
        if self.n <= _SCALAR_MAX_N:
            return self._field_scalar(tuple(modes))
        return self._field_vector(tuple(modes))

    def _field_scalar(self, modes: tuple[int, ...]) -> Callable[[float, NDArray], NDArray]:
        n, v0, extra = self.n, self.v0, self.extra
        K, C = self.stiffness, self.damping
        rows = []  # per mass: (i, mode, 1/m, K row nonzeros, C row nonzeros, kinetic)
        for i, mode in enumerate(modes):
            krow = tuple((j, float(K[i, j])) for j in range(n) if K[i, j] != 0.0)
            crow = tuple((j, float(C[i, j])) for j in range(n) if C[i, j] != 0.0)
            rows.append((i, mode, float(mode), krow, crow, self.laws[i].kinetic))
        masses = [float(m) for m in self.masses]

        def rhs(t: float, y: NDArray) -> NDArray:
            s = y.tolist()
            x, v = s[0::2], s[1::2]
            e = None
            if extra is not None:
                e = np.broadcast_to(extra(t, np.array(x), np.array(v)), (n,)).tolist()
            out = []
            for i, mode, sgn, krow, crow, kinetic in rows:
                if mode == STICK:
                    out += (v0, 0.0)
                    continue
                f = 0.0
                for j, k in krow:
                    f -= k * x[j]
                for j, c in crow:
                    f -= c * v[j]
                if e is not None:
                    f += e[i]
                if mode != FREE:
                    f += kinetic(v0 - v[i], sgn)
                out += (v[i], f / masses[i])
            return np.array(out)

        return rhs

    def _field_vector(self, modes: tuple[int, ...]) -> Callable[[float, NDArray], NDArray]:
        v0 = self.v0
        mode_arr = np.array(modes)
        stuck = mode_arr == STICK
        slip = np.nonzero((mode_arr == SLIP_POS) | (mode_arr == SLIP_NEG))[0]
        signs = mode_arr[slip].astype(float)
        inv_m = 1.0 / self.masses
        laws = [self.laws[i] for i in slip]
        shared = bool(laws) and all(law == laws[0] for law in laws)

        def rhs(t: float, y: NDArray) -> NDArray:
            v = y[1::2]
            f = self.force_columns(t, y)
            if slip.size:
                w = v0 - v[slip]
                if shared:
                    f[slip] += laws[0].kinetic(w, signs)
                else:
                    f[slip] += [law.kinetic(w[k], signs[k]) for k, law in enumerate(laws)]
            out = np.empty_like(y)
            out[0::2] = np.where(stuck, v0, v)
            out[1::2] = np.where(stuck, 0.0, f * inv_m)
            return out

        return rhs

    def force_rate(self, i: int, t: float, y: NDArray[np.float64], modes: Sequence[int]) -> float:
        """``dF_i/dt`` along the flow with mass ``i`` stuck and the others in ``modes``.

        Exact for the linear part (``-K_i. v - C_i. a``); the extra force's contribution
        is a central difference along the flow.  Only used to break ties on the
        boundary ``|F_i| = F_s,i``.
        """
        trial = list(modes)
        trial[i] = STICK
        yy = np.array(y, dtype=float)
        yy[2 * i + 1] = self.v0
        dy = np.asarray(self.vector_field(trial)(t, yy), dtype=float)
        rate = float(-(self.stiffness[i] @ dy[0::2]) - self.damping[i] @ dy[1::2])
        if self.extra is not None:
            h = 1e-6 * max(1.0, abs(t))
            x, v = yy[0::2], yy[1::2]
            fp = np.broadcast_to(self.extra(t + h, x + h * dy[0::2], v + h * dy[1::2]), x.shape)
            fm = np.broadcast_to(self.extra(t - h, x - h * dy[0::2], v - h * dy[1::2]), x.shape)
            rate += float(fp[i] - fm[i]) / (2.0 * h)
        return rate


def mode_at_belt_speed(s: ExactSystem, i: int, t: float, y: NDArray, modes: Sequence[int]) -> int:
    """Mode of mass ``i`` (with friction, ``w_i = 0``) decided from its applied force:
    stick if ``|F_i| <= F_s,i``, else slip in the direction of ``F_i``; on the boundary
    (to a tiny tolerance) the sign of ``dF_i/dt`` decides."""
    fs = float(s.laws[i].static)
    yy = np.array(y, dtype=float)
    yy[2 * i + 1] = s.v0
    f = float(s.force_columns(t, yy)[i])
    tol = TOL_F_REL * max(1.0, fs)
    if f > fs + tol:
        return SLIP_NEG
    if f < -fs - tol:
        return SLIP_POS
    if f >= fs - tol and s.force_rate(i, t, yy, modes) > 0.0:
        return SLIP_NEG
    if f <= -fs + tol and s.force_rate(i, t, yy, modes) < 0.0:
        return SLIP_POS
    return STICK


@dataclass(frozen=True)
class _Switching:
    """A terminal switching condition ``g(t, y)`` of one mass for the current segment.

    ``g`` is vectorised over states of shape ``(2n,)`` or ``(2n, k)``.  Inside the
    segment ``side * g > 0``; the segment ends when ``g`` crosses zero towards the other
    side.  ``tol`` is the size of a wrong-side excursion that counts as a missed event.
    """

    mass: int
    tag: str
    side: float
    g: Callable[[Any, NDArray], Any]
    tol: float


def _attach(fun: Callable[[float, NDArray], Any], terminal: bool, direction: float) -> Any:
    fun.terminal = terminal  # type: ignore[attr-defined]
    fun.direction = direction  # type: ignore[attr-defined]
    return fun


def switching_conditions(s: ExactSystem, modes: Modes) -> list[_Switching]:
    """Terminal conditions: ``"w"`` (a slipping mass reaches the belt speed), ``"up"`` /
    ``"down"`` (a stuck mass: ``F = F_s`` upwards / ``F = -F_s`` downwards)."""
    v0 = s.v0
    tol_w = TOL_W_REL * max(1.0, abs(v0))
    K, C, extra = s.stiffness, s.damping, s.extra
    out: list[_Switching] = []
    for i, mode in enumerate(modes):
        fs = float(s.laws[i].static)
        tol_f = TOL_F_REL * max(1.0, fs)
        if mode in (SLIP_POS, SLIP_NEG):
            out.append(
                _Switching(i, "w", float(mode), lambda _t, y, iv=2 * i + 1: v0 - y[iv], tol_w)
            )
        elif mode == STICK:
            if extra is None:

                def force(t: Any, y: NDArray, kr: NDArray = K[i], cr: NDArray = C[i]) -> Any:
                    return -(kr @ y[0::2]) - cr @ y[1::2]

            else:

                def force(t: Any, y: NDArray, i: int = i) -> Any:
                    return s.force_columns(t, y)[i]

            out.append(_Switching(i, "up", -1.0, lambda t, y, f=force, c=fs: f(t, y) - c, tol_f))
            out.append(_Switching(i, "down", 1.0, lambda t, y, f=force, c=fs: f(t, y) + c, tol_f))
    return out


def scipy_events(conds: list[_Switching], modes: Modes, t_seg0: float) -> list[Any]:
    """solve_ivp event callables: the terminal conditions (each returning its inside
    value ``side`` at the segment start ``t_seg0``), then non-terminal ``v_i = 0``."""
    evs: list[Any] = []
    for c in conds:

        def ev(t: float, y: NDArray, c: _Switching = c) -> float:
            return c.side if t <= t_seg0 else float(c.g(t, y))

        evs.append(_attach(ev, True, -c.side))
    for i, mode in enumerate(modes):
        if mode != STICK:
            evs.append(_attach(lambda _t, y, iv=2 * i + 1: y[iv], False, 0.0))
    return evs


def missed_crossing(
    conds: list[_Switching], sol: Any, step_ts: NDArray[np.float64], t_seg0: float
) -> tuple[float, int] | None:
    """Earliest crossing missed by the step-end sign test of solve_ivp, if any.

    Each step is sampled at interior points; a condition found beyond its tolerance on
    the wrong side signals a double zero crossing inside one step.  Returns the crossing
    time (Brent's method on the dense output) and the condition index, or ``None``.
    """
    if step_ts.size < 2 or not conds:
        return None
    frac = np.linspace(0.0, 1.0, _GUARD_SAMPLES + 2)[1:]
    ts = (step_ts[:-1, None] + np.diff(step_ts)[:, None] * frac[None, :]).ravel()
    ys = np.asarray(sol(ts), dtype=float)
    best: tuple[float, int] | None = None
    for k, c in enumerate(conds):
        h = c.side * np.asarray(c.g(ts, ys), dtype=float)
        bad = np.nonzero(h < -c.tol)[0]
        if bad.size == 0:
            continue
        jb = int(bad[0])
        good = np.nonzero(h[:jb] >= 0.0)[0]
        ta = float(ts[good[-1]]) if good.size else t_seg0
        tb = float(ts[jb])

        def hfun(t: float, c: _Switching = c) -> float:
            return 1.0 if t <= t_seg0 else c.side * float(c.g(t, np.asarray(sol(t))))

        root = float(brentq(hfun, ta, tb, xtol=4 * _EPS, rtol=4 * _EPS))
        if best is None or root < best[0]:
            best = (root, k)
    return best


def switch_kind(before: int, after: int) -> str:
    if before == STICK:
        return "break_ahead" if after == SLIP_NEG else "break_behind"
    if after == STICK:
        return "stick"
    return "reverse" if after != before else "graze"


def finite_state(y: ArrayLike, n: int) -> NDArray[np.float64]:
    """``y`` as a finite float array of shape ``(2n,)`` (a ``ValueError`` otherwise)."""
    arr = np.array(y, dtype=float).reshape(-1)
    if arr.size != 2 * n or not np.all(np.isfinite(arr)):
        raise ValueError(f"the state must be 2 n = {2 * n} finite numbers, got {y!r}")
    return arr
