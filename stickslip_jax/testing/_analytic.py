"""Closed-form solutions used to check the reference integrator itself."""

from __future__ import annotations

import cmath
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["coulomb_limit_cycle", "linear_oscillator"]


def coulomb_limit_cycle(
    m: float, k: float, static: float, kinetic: float, v0: float
) -> dict[str, float]:
    r"""The stick-slip limit cycle of one mass on a belt with Coulomb friction.

    Model: ``m x'' = -k x + T``, belt speed ``v0`` (no damping), static limit
    ``F_s > F_k`` (kinetic level).  Written for ``v0 > 0``; ``v0 < 0`` is its mirror
    image ``x -> -x``.  With ``omega = sqrt(k / m)``:

    * **Stick** (``x' = v0``): the spring force ``F = -k x`` falls while the mass rides
      on the belt, until ``F = -F_s``: break-away at ``x_b = F_s / k`` (behind the belt,
      ``w > 0``).
    * **Slip** (``w > 0``, ``T = +F_k``): harmonic motion about ``x_c = F_k / k``.  With
      ``u = x - x_c``, ``u(0) = d = (F_s - F_k) / k``, ``u'(0) = v0``::

          u(tau) = R sin(omega tau + theta),   R = sqrt(d**2 + (v0 / omega)**2),
          theta = atan2(d omega, v0)  in (0, pi/2).

      ``u' = R omega cos(omega tau + theta) < v0`` for ``omega tau in (0, 2 pi - 2
      theta)``; the mass re-attains the belt speed at ``omega tau = 2 pi - 2 theta``,
      where ``u = -R sin(theta) = -d``: the break-away offset mirrored about ``x_c``,
      ``x_s = x_c - d = (2 F_k - F_s) / k``.  There ``F = F_s - 2 F_k`` and
      ``|F| <= F_s`` holds because ``0 <= F_k <= F_s``, so the mass sticks again
      (it would pass through only for ``F_k > F_s``, which Coulomb friction excludes).
    * Hence ``slip_time = (2 pi - 2 theta) / omega``, ``stick_time = (x_b - x_s) / v0
      = 2 (F_s - F_k) / (k v0)``, ``period = slip_time + stick_time``.  The slip covers
      ``omega tau + theta = pi/2`` and ``3 pi/2``, so ``x_max = x_c + R``,
      ``x_min = x_c - R`` and the amplitude ``A = (x_max - x_min) / 2 = R``.

    Any start at belt speed with ``|k x| <= F_s`` (e.g. ``x = 0, x' = v0``) sticks and is
    on the cycle from its first break-away on.

    Returns:
        ``period``, ``stick_time``, ``slip_time``, ``amplitude``, ``x_max``, ``x_min``,
        ``x_break`` (break-away position), ``x_stick`` (where the stick begins),
        ``omega``.
    """
    m, k, fs, fk, v0 = (float(a) for a in (m, k, static, kinetic, v0))
    if not (m > 0.0 and k > 0.0 and v0 != 0.0):
        raise ValueError("need m > 0, k > 0 and v0 != 0")
    if not 0.0 <= fk < fs:
        raise ValueError("need 0 <= kinetic < static (no stick phase otherwise)")
    sgn = 1.0 if v0 > 0.0 else -1.0
    speed = abs(v0)
    omega = math.sqrt(k / m)
    d = (fs - fk) / k
    radius = math.hypot(d, speed / omega)
    theta = math.atan2(d * omega, speed)
    slip = (2.0 * math.pi - 2.0 * theta) / omega
    stick = 2.0 * d / speed
    centre = sgn * fk / k
    x_hi, x_lo = centre + radius, centre - radius
    return {
        "period": slip + stick,
        "stick_time": stick,
        "slip_time": slip,
        "amplitude": radius,
        "x_max": x_hi,
        "x_min": x_lo,
        "x_break": sgn * fs / k,
        "x_stick": centre - sgn * d,
        "omega": omega,
    }


def linear_oscillator(
    m: float,
    c: float,
    k: float,
    x0: float,
    v0: float,
    ts: ArrayLike,
    *,
    F: float = 0.0,
    Omega: float = 0.0,
    phase: float = 0.0,
) -> NDArray[np.float64]:
    r"""Exact solution of ``m x'' + c x' + k x = F cos(Omega t + phase)``.

    ``x = x_p + x_h``: the steady state ``x_p = Re(X e^{i (Omega t + phase)})`` with
    ``X = F / (k - m Omega**2 + i c Omega)``, and ``x_h = A e^{r_1 t} + B e^{r_2 t}``
    with the (complex) roots ``r_{1,2}`` of ``m r**2 + c r + k = 0`` and ``A, B`` fitted
    to ``x(0) = x0``, ``x'(0) = v0``.  Critical damping (a double root) and undamped
    resonance are refused.

    Returns:
        Array ``(len(ts), 2)`` with columns ``(x, x')``.
    """
    t = np.asarray(ts, dtype=float).ravel()
    disc = cmath.sqrt(c * c - 4.0 * m * k)
    if abs(disc) < 1e-12 * max(1.0, abs(c), math.sqrt(abs(m * k))):
        raise ValueError("critical damping (double root) is not supported")
    r1, r2 = (-c + disc) / (2.0 * m), (-c - disc) / (2.0 * m)
    denom = complex(k - m * Omega * Omega, c * Omega)
    if F != 0.0 and denom == 0:
        raise ValueError("undamped resonance is not supported")
    X = F / denom if F != 0.0 else 0j
    e0 = cmath.exp(1j * phase)
    xp0 = (X * e0).real
    vp0 = (1j * Omega * X * e0).real
    # A + B = x0 - xp0,  r1 A + r2 B = v0 - vp0
    b = ((v0 - vp0) - r1 * (x0 - xp0)) / (r2 - r1)
    a = (x0 - xp0) - b
    e1, e2 = np.exp(r1 * t), np.exp(r2 * t)
    ep = X * np.exp(1j * (Omega * t + phase))
    x = (a * e1 + b * e2 + ep).real
    v = (a * r1 * e1 + b * r2 * e2 + 1j * Omega * ep).real
    return np.stack([x, v], axis=1)
