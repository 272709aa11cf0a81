"""Agreement between chaos indicators over a classification Dataset.

Each indicator present in the Dataset gives a chaotic/regular verdict per grid point;
:func:`indicator_agreement` tabulates them pairwise (confusion matrices, fraction of
points agreeing, Cohen's kappa) and prints as a text table.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

__all__ = [
    "DEFAULT_LYAPUNOV_THRESHOLD",
    "DEFAULT_ZERO_ONE_THRESHOLD",
    "Agreement",
    "indicator_agreement",
]

#: Lyapunov exponent [1/s] above which a point counts as chaotic. Finite-time exponents
#: of periodic points over the default 300 s of :class:`~stickslip_jax.LyapunovExponent`
#: lie within a few 1e-3 s-1 of zero (0 .. 0.004 s-1 at the paper's regular points of
#: Figs. 9-11); the chaotic points of the paper's sections have 0.02 .. 0.15 s-1 (0.039
#: at Fig. 7). Over the paper's 60 s window the periodic ones reach 0.015 s-1 and no
#: threshold separates them.
DEFAULT_LYAPUNOV_THRESHOLD: float = 0.01

#: The 0-1 test's K above which a point counts as chaotic (K is near 0 for regular
#: and near 1 for chaotic motion).
DEFAULT_ZERO_ONE_THRESHOLD: float = 0.5

_ORDER = ("twin", "lyapunov", "orbit", "zero_one", "ensemble")
_VARIABLE = {
    "twin": "chaotic",
    "lyapunov": "lyapunov",
    "orbit": "orbit_chaotic",
    "zero_one": "zero_one",
    "ensemble": "chaos_verdict",
}
#: ``chaos_verdict`` codes (``indicators.VERDICT_MEANINGS``).
_UNCERTAIN, _CHAOTIC = 1, 2


@dataclass(frozen=True)
class Agreement:
    """Pairwise agreement of chaos verdicts over the points of a Dataset.

    **Attributes:**

    - ``indicators``: the indicators compared, in the order
      ``twin, lyapunov, orbit, zero_one, ensemble``.
    - ``n_points``: points compared (no failed solve); ``n_excluded``: failed points.
      A pair with ``ensemble`` compares the points where its verdict is not
      ``uncertain`` (``uncertain["ensemble"]`` of the ``n_points`` are left out).
    - ``reduction``: how per-oscillator verdicts become one per point:
      ``"either oscillator"``
      (chaotic if either oscillator is) or ``"oscillator 1"`` / ``"oscillator 2"``.
    - ``thresholds``: the thresholds of the continuous indicators.
    - ``chaotic``: points called chaotic, per indicator.
    - ``confusion``: per pair ``(a, b)``, a 2x2 integer array; rows are ``a``'s verdict
      and columns ``b``'s (0 regular, 1 chaotic): ``[[both regular, only b chaotic],
      [only a chaotic, both chaotic]]``.
    - ``fraction_agreeing``: per pair, the fraction of points with the same verdict.
    - ``kappa``: per pair, Cohen's kappa (agreement beyond chance; NaN when undefined).
    - ``uncertain``: per indicator with a third verdict (``ensemble``), its points
      ``uncertain`` among the ``n_points``.
    """

    indicators: tuple[str, ...]
    n_points: int
    n_excluded: int
    reduction: str
    thresholds: dict[str, float]
    chaotic: dict[str, int]
    confusion: dict[tuple[str, str], np.ndarray] = field(repr=False)
    fraction_agreeing: dict[tuple[str, str], float]
    kappa: dict[tuple[str, str], float]
    uncertain: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain, JSON-friendly data (pairs as ``"a vs b"`` keys, lists for arrays)."""
        return {
            "indicators": list(self.indicators),
            "n_points": self.n_points,
            "n_excluded": self.n_excluded,
            "reduction": self.reduction,
            "thresholds": dict(self.thresholds),
            "chaotic": dict(self.chaotic),
            "uncertain": dict(self.uncertain),
            "pairs": {
                f"{a} vs {b}": {
                    "confusion": self.confusion[a, b].tolist(),
                    "fraction_agreeing": self.fraction_agreeing[a, b],
                    "kappa": self.kappa[a, b],
                }
                for a, b in self.confusion
            },
        }

    def table(self) -> str:
        """The agreement as a text table."""
        n = self.n_points
        lines = [
            f"Chaos indicator agreement over {n} points ({self.n_excluded} failed points "
            f"excluded); chaotic = {self.reduction}",
            "thresholds: twin and orbit: divergence > alpha"
            + "".join(f"; {k} > {v:g}" for k, v in self.thresholds.items()),
            "called chaotic: "
            + ", ".join(
                f"{k} {c} ({100 * c / n:.0f}%)" if n else f"{k} {c}"
                for k, c in self.chaotic.items()
            ),
        ]
        lines += [
            f"{k}: {c} uncertain points, left out of its pairs" for k, c in self.uncertain.items()
        ]
        if self.confusion:
            head = (
                f"{'A vs B':<22}{'both reg':>9}{'B only':>8}{'A only':>8}{'both ch':>9}"
                f"{'agree':>8}{'kappa':>7}"
            )
            lines += [head, "-" * len(head)]
            for (a, b), m in self.confusion.items():
                lines.append(
                    f"{a + ' vs ' + b:<22}{m[0, 0]:>9d}{m[0, 1]:>8d}{m[1, 0]:>8d}{m[1, 1]:>9d}"
                    f"{self.fraction_agreeing[a, b]:>8.3f}{self.kappa[a, b]:>7.2f}"
                )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def _kappa(m: np.ndarray) -> float:
    n = m.sum()
    if n == 0:
        return float("nan")
    po = np.trace(m) / n
    pe = float((m.sum(0) * m.sum(1)).sum()) / n**2
    return float("nan") if pe == 1 else float((po - pe) / (1 - pe))


def indicator_agreement(
    ds: xr.Dataset,
    *,
    lyapunov_threshold: float = DEFAULT_LYAPUNOV_THRESHOLD,
    zero_one_threshold: float = DEFAULT_ZERO_ONE_THRESHOLD,
    oscillator: int | None = None,
) -> Agreement:
    """Tabulate how the chaos indicators of a ``classify_grid`` Dataset agree.

    Verdicts: ``twin``: ``chaotic``; ``lyapunov``: ``lyapunov > lyapunov_threshold``
    [1/s]; ``orbit``: ``orbit_chaotic``; ``zero_one``: ``zero_one > zero_one_threshold``;
    ``ensemble``: ``chaos_verdict == chaotic`` (its ``uncertain`` points are left out of
    its pairs). Every indicator whose variable is in ``ds`` is compared with every other
    one; only points with ``status == 0`` (and ``lyapunov_status == 0``,
    ``zero_one_status == 0``, ``ensemble_status == 0`` where those indicators are
    compared) count. The points are those of the swept dimensions (``status``'s); other
    dimensions (``maximum`` of the ``maxima`` indicator) are not looked at.
    Per-oscillator verdicts are combined with "either oscillator" (``oscillator=None``)
    or taken for one ``oscillator`` (1 .. n).

    Returns an :class:`Agreement`; ``print(result)`` shows the table.

    Example:

    >>> import numpy as np, stickslip_jax as ss
    >>> ds = ss.classify_grid(v0=np.array([1.0, 2.5]), T01=30.0, T02=19.62,
    ...                       indicators=("twin", "lyapunov"))  # Figs. 7 and 9
    >>> ss.indicator_agreement(ds).fraction_agreeing["twin", "lyapunov"]
    1.0
    """
    if not isinstance(ds, xr.Dataset):
        raise ValueError(f"`ds` must be an xarray.Dataset from classify_grid, got {type(ds)!r}.")
    for name, value in (("lyapunov_threshold", lyapunov_threshold),):
        if not np.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}.")
    if not (np.isfinite(zero_one_threshold) and 0 <= zero_one_threshold <= 1):
        raise ValueError(f"`zero_one_threshold` must lie in [0, 1], got {zero_one_threshold!r}.")
    if oscillator is not None and (
        "oscillator" not in ds.coords or oscillator not in ds["oscillator"].values.tolist()
    ):
        raise ValueError(
            f"`oscillator` must be None or one of the Dataset's oscillators, got {oscillator!r}."
        )
    present = tuple(k for k in _ORDER if _VARIABLE[k] in ds)
    if not present:
        raise ValueError(
            "`ds` holds no chaos indicator (none of "
            f"{', '.join(_VARIABLE.values())}); is it a classify_grid Dataset?"
        )

    point_dims = []
    for name in (*(_VARIABLE[k] for k in present), "status"):
        if name in ds:
            point_dims += [d for d in ds[name].dims if d != "oscillator" and d not in point_dims]

    def flat(da: xr.DataArray) -> np.ndarray:
        if "oscillator" in da.dims:
            da = da.any("oscillator") if oscillator is None else da.sel(oscillator=oscillator)
        da = da.transpose(*[d for d in point_dims if d in da.dims])
        return np.broadcast_to(np.asarray(da.values), [ds.sizes[d] for d in point_dims]).ravel()

    verdicts, undecided = {}, {}
    for k in present:
        var = ds[_VARIABLE[k]]
        if k == "lyapunov":
            var = var > lyapunov_threshold
        elif k == "zero_one":
            var = var > zero_one_threshold
        elif k == "ensemble":
            undecided[k] = flat(var == _UNCERTAIN).astype(bool)
            var = var == _CHAOTIC
        else:
            var = var != 0
        verdicts[k] = flat(var).astype(bool)
    # Either oscillator: chaotic if one is; else uncertain if one is.
    undecided = {k: u & ~verdicts[k] for k, u in undecided.items()}
    ok = np.ones_like(next(iter(verdicts.values())), dtype=bool)
    for name in ("status", *(f"{k}_status" for k in present)):
        if name in ds:
            ok &= flat(ds[name] == 0).astype(bool)

    confusion, agree, kappa = {}, {}, {}
    for a, b in itertools.combinations(present, 2):
        keep = ok.copy()
        for k in (a, b):
            if k in undecided:
                keep &= ~undecided[k]
        va, vb = verdicts[a][keep], verdicts[b][keep]
        m = np.array(
            [[np.sum(~va & ~vb), np.sum(~va & vb)], [np.sum(va & ~vb), np.sum(va & vb)]],
            dtype=np.int64,
        )
        confusion[a, b] = m
        agree[a, b] = float(np.trace(m) / m.sum()) if m.sum() else float("nan")
        kappa[a, b] = _kappa(m)
    thresholds = {}
    if "lyapunov" in present:
        thresholds["lyapunov"] = float(lyapunov_threshold)
    if "zero_one" in present:
        thresholds["zero_one"] = float(zero_one_threshold)
    return Agreement(
        indicators=present,
        n_points=int(ok.sum()),
        n_excluded=int((~ok).sum()),
        reduction="either oscillator" if oscillator is None else f"oscillator {oscillator}",
        thresholds=thresholds,
        chaotic={k: int(v[ok].sum()) for k, v in verdicts.items()},
        confusion=confusion,
        fraction_agreeing=agree,
        kappa=kappa,
        uncertain={k: int(u[ok].sum()) for k, u in undecided.items()},
    )
