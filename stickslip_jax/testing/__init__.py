"""Exact, event-driven reference integrator: the ground truth of the test suite.

``n`` masses ride on a belt moving at ``v0``; with the state
``y = (x_1, v_1, ..., x_n, v_n)`` and ``w_i = v0 - v_i``::

    m_i x_i'' = F_i(t, x, v) + T_i(w_i),      F = -K x - C v + f(t, x, v)

Each mass has a friction law (static limit ``F_s,i``, kinetic law ``T_i(w, s)``,
``s = sign(w)``): a mass at ``w_i = 0`` sticks while ``|F_i| <= F_s,i`` and breaks away
in the direction of ``F_i`` once ``|F_i| > F_s,i``; ``F_s,i = 0`` is a frictionless
mass.  :func:`solve_exact` integrates every smooth piece with SciPy's DOP853 and locates
every stick, break-away and reversal as an event (see :mod:`._exact`), so the result is
exact to the integration tolerances — no smoothing.

This subpackage depends only on NumPy and SciPy and shares no numerical code with the
(smoothed, JAX) library it checks.  Its modules import no JAX; only
:func:`exact_system` (the converter from the library's model objects, also used when
:func:`solve_exact` is given one) imports :mod:`stickslip_jax.models`.  (Importing it as
``stickslip_jax.testing`` still runs the parent package's ``__init__``, which does.)

Masses are numbered from 0 in ``mass`` fields, ``extrema(i, ...)`` and per-oscillator
arrays; component names (``"x1"``, ``"v2"``) and forcing ``mass`` arguments are 1-based
as in the library.
"""

from ._analytic import (
    coulomb_limit_cycle as coulomb_limit_cycle,
    linear_oscillator as linear_oscillator,
)
from ._convert import (
    DEFAULT_Y0 as DEFAULT_Y0,
    CubicSpringForce as CubicSpringForce,
    HarmonicForce as HarmonicForce,
    Params as Params,
    exact_system as exact_system,
)
from ._ensemble import reference_ensemble as reference_ensemble
from ._exact import (
    ExactSolution as ExactSolution,
    Segment as Segment,
    SwitchEvent as SwitchEvent,
    solve_exact as solve_exact,
)
from ._indicators import (
    benettin_exponent as benettin_exponent,
    reference_indicators as reference_indicators,
    separation_growth as separation_growth,
    stick_class as stick_class,
)
from ._laws import (
    CoulombLaw as CoulombLaw,
    CubicLaw as CubicLaw,
    FrictionLaw as FrictionLaw,
    Frictionless as Frictionless,
    InverseVelocityLaw as InverseVelocityLaw,
    StribeckLaw as StribeckLaw,
)
from ._maxima import (
    exact_maxima as exact_maxima,
    sequence_period as sequence_period,
)
from ._system import (
    FREE as FREE,
    MODE_NAMES as MODE_NAMES,
    SLIP_NEG as SLIP_NEG,
    SLIP_POS as SLIP_POS,
    STICK as STICK,
    ExactSystem as ExactSystem,
)
