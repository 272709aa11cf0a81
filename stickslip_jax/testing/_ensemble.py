"""The exact reference of the twin ensemble: the paper's twin test for many twins in
given directions, each solved exactly (event-driven)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._convert import resolve_system
from ._exact import solve_exact

__all__ = ["reference_ensemble"]


def reference_ensemble(
    system: Any,
    directions: ArrayLike,
    *,
    y0: ArrayLike | None = None,
    omega: ArrayLike | None = None,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    alpha: float = 1.0 / 3.0,
    perturbation: float = 0.005,
    dt_sample: float = 1e-3,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> dict[str, Any]:
    """Exact chaos probability of the twin ensemble with the given offset directions.

    ``A_i = (max x_i - min x_i) / 2`` of the exact nominal solution over the window;
    twin ``k`` starts at ``y0`` shifted by ``perturbation * A_i * (c_ki, omega_i s_ki)``
    in ``(x_i, v_i)``, where ``(c_ki, s_ki) = directions[k, i]`` (shape
    ``(n_twins, n, 2)``, e.g. ``stickslip_jax.ensemble_directions(seed, n_twins, n)``);
    ``D_ki = max |x_i - x~_ki| / A_i`` over a uniform grid of step ``dt_sample`` covering
    the window.

    Args:
        system: An :class:`ExactSystem`, :class:`Params` or library model.
        directions: ``(n_twins, n, 2)`` unit directions.
        omega: Velocity scale per mass [1/s]; ``None``: ``sqrt(K_ii / m_i)`` of the
            system's stiffness matrix (1 where that is not positive).

    Returns:
        A dict: ``A`` ``(n,)``, ``omega`` ``(n,)``, ``D`` ``(n_twins, n)``,
        ``probability`` (fraction of twins with ``D > alpha``), ``error``
        (``sqrt(p (1 - p) / n_twins)``), ``median`` (of ``D`` over the twins).
    """
    s, _ = resolve_system(system)
    nominal = solve_exact(system, y0, t_end, rtol=rtol, atol=atol)
    n = s.n
    d = np.asarray(directions, dtype=float)
    if d.ndim != 3 or d.shape[1:] != (n, 2):
        raise ValueError(f"`directions` must have shape (n_twins, {n}, 2), got {d.shape}")
    if omega is None:
        k = np.diag(s.stiffness) / s.masses
        omega = np.where(k > 0, np.sqrt(np.where(k > 0, k, 1.0)), 1.0)
    omega = np.broadcast_to(np.asarray(omega, dtype=float), (n,))
    ext = [nominal.extrema(i, t_transient, t_end) for i in range(n)]
    amp = 0.5 * np.array([hi - lo for lo, hi in ext])

    n_grid = max(1, round((t_end - t_transient) / dt_sample))
    ts = np.linspace(t_transient, t_end, n_grid + 1)
    xa = nominal.sample(ts)[:, 0::2]
    div = np.empty((d.shape[0], n))
    for k in range(d.shape[0]):
        y_twin = nominal.y0.copy()
        y_twin[0::2] += perturbation * amp * d[k, :, 0]
        y_twin[1::2] += perturbation * amp * omega * d[k, :, 1]
        twin = solve_exact(system, y_twin, t_end, rtol=rtol, atol=atol)
        diff = np.max(np.abs(xa - twin.sample(ts)[:, 0::2]), axis=0)
        for i in range(n):
            if amp[i] > 0.0:
                div[k, i] = diff[i] / amp[i]
            else:
                div[k, i] = 0.0 if diff[i] == 0.0 else math.inf
    p = np.mean(div > alpha, axis=0)
    return {
        "A": amp,
        "omega": omega,
        "D": div,
        "probability": p,
        "error": np.sqrt(p * (1 - p) / d.shape[0]),
        "median": np.median(div, axis=0),
    }
