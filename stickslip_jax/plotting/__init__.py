"""Plotting of classification maps and trajectories (matplotlib only).

This package reproduces the figures of Awrejcewicz, Dzyubak & Grebogi (2005),
"Estimation of chaotic and regular (stick-slip and slip-slip) oscillations exhibited by
coupled oscillators with dry friction", for any number of oscillators (a single mass, the
paper's two, chains of blocks):

* Figures 3-4 -- domains of chaotic vibration of one oscillator over a two-parameter
  section, :func:`plot_chaos_map`, and :func:`plot_chaos_congruence` to compare the
  oscillators directly (which of two is chaotic, or how many of ``n``);
* Figures 5-6 -- domains of stick-slip / slip-slip motion classified by the maximum stick
  ("adhesion") time, with crosses where condition (5) holds although
  ``max dt_st < 0.5``, :func:`plot_stick_class_map`;
* the twin ensemble's chaos probability with the uncertain points circled, as a map or
  (a 1-D sweep) as strips, :func:`plot_chaos_probability_map`;
* one-parameter sweeps (e.g. a single mass over ``v0``) as one coloured strip per
  oscillator, :func:`plot_chaos_strips` and :func:`plot_stick_class_strips`;
* all of it at once, one column per oscillator (or strips for a 1-D sweep),
  :func:`plot_classification`;
* orbit (bifurcation) diagrams, the local maxima of ``x_i`` against a swept parameter with
  the twin test's verdict (when present) and the failed points as hatched bands,
  :func:`plot_orbit_diagram`, and the periodicity (period-n /
  aperiodic regular / chaotic) as a map or strips, :func:`plot_periodicity_map`;
* Figures 7-13 -- phase portraits ``x_i`` vs ``x_i'`` with the stick segments highlighted,
  :func:`plot_phase_portrait`, and plain time histories, :func:`plot_time_series`.

The functions only take :class:`xarray.Dataset` objects (the outputs of ``classify_grid``
and ``simulate``, whose ``oscillator`` coordinate is ``1..n``) and depend on numpy, xarray
and matplotlib; no module of this package imports jax or the rest of ``stickslip_jax``.
Every ``oscillator=`` / ``oscillators=`` argument takes values of the ``oscillator``
coordinate and raises a ``ValueError`` naming the argument otherwise.  Left to choose,
the maps of one oscillator (chaos, stick classes, chaos probability, periodicity, orbit
diagram) draw the first; :func:`plot_classification`, the strips
(:func:`plot_chaos_strips`, :func:`plot_stick_class_strips`, the strips of
:func:`plot_chaos_probability_map`), :func:`plot_phase_portrait` and
:func:`plot_time_series` draw at most the first 4 and warn when that leaves some out
(:func:`plot_classification` also names the oscillators shown in the figure title);
:func:`plot_chaos_congruence` and the strips of :func:`plot_periodicity_map` draw all.

Every function except :func:`plot_classification` accepts an existing ``ax``
(:func:`plot_phase_portrait` one Axes per oscillator drawn) and otherwise creates a new
figure with :func:`matplotlib.pyplot.subplots`; :func:`plot_classification` builds its
own multi-panel figure and takes ``figsize`` instead.  Each returns a
:class:`PlotResult` ``(fig, ax, artists)`` so that callers (and tests) can inspect what
was drawn.  Axis labels read ``"<long_name> <symbol> [<units>]"`` from the CF
attributes (without a symbol already in ``long_name``, nor units of a flag) and wrap
onto several lines beyond 40 characters.

Points given one by one (``classify_points``: the dimension ``point``, the varied
parameters as coordinates along it) are drawn by the same functions: a map draws one
marker per point at its ``(x, y)``, coloured as a grid's cell (a failed point grey
with a dark cross; ``artists["points"]``, the marker collection in point order, with
``artists["mesh"]`` None; the chaos probability's markers are ``artists["mesh"]``), and
a sample of one varied parameter with distinct values (for instance one line selected
from a larger sample) is drawn as that 1-D sweep's strips or orbit diagram.

Colour choices: categorical maps use discrete samples of *cividis* (monotone lightness,
readable in grey scale and by colour-blind readers; the two-oscillator congruence map adds
the Okabe-Ito orange and blue, still ordered in lightness); cells whose integration failed
(``status != 0``) are drawn light grey with a dense cross hatch (in an orbit diagram, a
hatched vertical band over the failed point) and are never counted as regular, chaotic
or in any stick class.  Cells without data (NaN) are left blank.
Phase portraits draw the orbit thin and dark and the stick segments thick and orange.

Layout: ``_common`` (result type, styles, oscillator selection), ``_grid`` (cells and the
categorical mesh), ``_maps`` (chaos and stick-class maps), ``_probability``
(the chaos-probability map and strips), ``_strips`` (the same as strips
of a 1-D sweep), ``_classification`` (congruence map, summary figure), ``_trajectories``
(phase portraits, time series), ``_orbit`` (orbit diagrams, periodicity maps),
``_points`` (points given one by one: their section and markers).
"""

from ._classification import (
    plot_chaos_congruence as plot_chaos_congruence,
    plot_classification as plot_classification,
)
from ._common import PlotResult as PlotResult
from ._maps import (
    plot_chaos_map as plot_chaos_map,
    plot_stick_class_map as plot_stick_class_map,
)
from ._orbit import (
    plot_orbit_diagram as plot_orbit_diagram,
    plot_periodicity_map as plot_periodicity_map,
)
from ._probability import plot_chaos_probability_map as plot_chaos_probability_map
from ._strips import (
    plot_chaos_strips as plot_chaos_strips,
    plot_stick_class_strips as plot_stick_class_strips,
)
from ._trajectories import (
    plot_phase_portrait as plot_phase_portrait,
    plot_time_series as plot_time_series,
)

__all__ = [
    "PlotResult",
    "plot_chaos_congruence",
    "plot_chaos_map",
    "plot_chaos_probability_map",
    "plot_chaos_strips",
    "plot_classification",
    "plot_orbit_diagram",
    "plot_periodicity_map",
    "plot_phase_portrait",
    "plot_stick_class_map",
    "plot_stick_class_strips",
    "plot_time_series",
]
