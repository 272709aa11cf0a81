"""stickslip_jax: batch simulation and chaos / stick-slip classification of two
friction-coupled oscillators on a moving belt, in JAX and diffrax.

Reproduces and extends Awrejcewicz, Dzyubak & Grebogi, *Estimation of chaotic and
regular (stick-slip and slip-slip) oscillations exhibited by coupled oscillators with dry
friction*, Nonlinear Dynamics 42 (2005).
"""

import importlib.metadata

from ._agreement import (
    Agreement as Agreement,
    indicator_agreement as indicator_agreement,
)
from ._chaos import (
    INDICATOR_NAMES as INDICATOR_NAMES,
    LyapunovExponent as LyapunovExponent,
    OrbitTest as OrbitTest,
    TwinTest as TwinTest,
    ZeroOneTest as ZeroOneTest,
    lyapunov_exponent as lyapunov_exponent,
    zero_one_test as zero_one_test,
)
from ._classify import (
    PAPER_SECTION_T01 as PAPER_SECTION_T01,
    PAPER_SECTION_T02 as PAPER_SECTION_T02,
    classify_grid as classify_grid,
    paper_axis as paper_axis,
)
from ._gradients import (
    amplitudes as amplitudes,
    sensitivity_map as sensitivity_map,
)
from ._indicators import (
    STATUS_MEANINGS as STATUS_MEANINGS,
    STICK_CLASS_MEANINGS as STICK_CLASS_MEANINGS,
)
from ._model import (
    DEFAULT_PARAMETERS as DEFAULT_PARAMETERS,
    DEFAULT_Y0 as DEFAULT_Y0,
    PARAMETER_NAMES as PARAMETER_NAMES,
    Params as Params,
    Regularisation as Regularisation,
)
from ._simulate import simulate as simulate
from ._store import (
    StoreError as StoreError,
    StoreIncompleteError as StoreIncompleteError,
    StoreStatus as StoreStatus,
    combine_store as combine_store,
    store_status as store_status,
)

__version__ = importlib.metadata.version("stickslip_jax")
