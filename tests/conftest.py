"""Test configuration: float64 and strict dtype promotion, as diffrax's test-suite does."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(scope="session")
def paper_points():
    """The paper's named points (v0, T01, T02) of Figures 7-13."""
    return {
        "fig7": (1.0, 30.0, 19.62),
        "fig8": (0.9, 29.43, 15.0),
        "fig9": (2.5, 30.0, 19.62),
        "fig10": (1.5, 0.5, 19.62),
        "fig11a": (1.4, 29.43, 40.0),
        "fig11b": (1.4, 29.43, 34.0),
        "fig12": (3.4, 41.0, 19.62),
        "fig13": (3.3, 29.43, 36.0),
    }
