"""stickslip_jax: batch simulation and chaos / stick-slip classification of belt-driven
friction oscillators, in JAX and diffrax.

Reproduces and extends Awrejcewicz, Dzyubak & Grebogi, *Estimation of chaotic and
regular (stick-slip and slip-slip) oscillations exhibited by coupled oscillators with dry
friction*, Nonlinear Dynamics 42 (2005), for the paper's two masses (the default) and any
other system of :mod:`stickslip_jax.models`.
"""

import importlib.metadata

# First: one JAX CPU device per core and a persistent compilation cache (``_setup``).
from . import _setup as _setup, models as models
from ._setup import MemoryMapWarning as MemoryMapWarning, keep_memory_maps as keep_memory_maps
from .api import (
    PAPER_SECTION_T01 as PAPER_SECTION_T01,
    PAPER_SECTION_T02 as PAPER_SECTION_T02,
    Agreement as Agreement,
    Execution as Execution,
    amplitudes as amplitudes,
    classify_grid as classify_grid,
    classify_points as classify_points,
    indicator_agreement as indicator_agreement,
    paper_axis as paper_axis,
    sensitivity_map as sensitivity_map,
    simulate as simulate,
)
from .indicators import (
    INDICATOR_NAMES as INDICATOR_NAMES,
    STICK_CLASS_MEANINGS as STICK_CLASS_MEANINGS,
    VERDICT_MEANINGS as VERDICT_MEANINGS,
    AbstractIndicator as AbstractIndicator,
    AbstractMonitoringIndicator as AbstractMonitoringIndicator,
    EnsembleTest as EnsembleTest,
    LyapunovExponent as LyapunovExponent,
    MaximaIndicator as MaximaIndicator,
    OrbitTest as OrbitTest,
    PointContext as PointContext,
    TwinTest as TwinTest,
    Variable as Variable,
    ZeroOneTest as ZeroOneTest,
    ensemble_directions as ensemble_directions,
    lyapunov_exponent as lyapunov_exponent,
    zero_one_test as zero_one_test,
)
from .io import (
    StoreDamageError as StoreDamageError,
    StoreError as StoreError,
    StoreIncompleteError as StoreIncompleteError,
    StoreStatus as StoreStatus,
    combine_store as combine_store,
    store_status as store_status,
)
from .models import parameter_values as _parameter_values
from .numerics import (
    STATUS_MEANINGS as STATUS_MEANINGS,
    Numerics as Numerics,
    Protocol as Protocol,
    Regularisation as Regularisation,
)

#: The paper's parameters and their defaults (``models.TwoMassBelt()``: section 5 of the
#: paper, ``v0, T01, T02`` at Figure 9's regular point).
DEFAULT_PARAMETERS: dict[str, float] = _parameter_values(models.TwoMassBelt())
#: Names of the paper's parameters, in their order.
PARAMETER_NAMES: tuple[str, ...] = tuple(DEFAULT_PARAMETERS)
#: The paper's initial state ``(x1, x1', x2, x2')``.
DEFAULT_Y0: tuple[float, ...] = models.TwoMassBelt().initial_state()

__version__ = importlib.metadata.version("stickslip_jax")
