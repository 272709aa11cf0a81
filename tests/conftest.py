"""Test configuration: float64 and strict dtype promotion, as diffrax's test-suite does."""

import equinox as eqx
import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

#: The test files that take a worker longest with an empty compilation cache (about 30
#: s to 200 s each on the 2-core machine, most of it compiling), longest first: xdist
#: hands them out first (``--dist loadfile --no-loadscope-reorder``), and the short ones
#: fill the gaps at the end, so that the two workers finish together.
LONGEST_FILES = (
    "test_systems.py",
    "test_chaos.py",
    "test_gradients.py",
    "test_batch.py",
    "test_api.py",
    "test_maxima.py",
    "test_notebooks.py",
    "test_setup.py",
    "test_paths.py",
    "test_store.py",
    "test_models.py",
    "test_sharding.py",
    "test_zarr_store.py",
    "test_cluster.py",
    "test_queue.py",
)


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    """The longest files first; the order within a file (pytest-randomly's) is kept."""
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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


#: What the batch functions of the two passes call at trace time, looked up in their
#: module (``stickslip_jax.sweep._passes``): the chunked form's passes and the queued
#: form's parts.
PASS_PARTS = (
    "nominal_pass",
    "twin_pass",
    "nominal_start",
    "nominal_outputs",
    "twin_start",
    "twin_outputs",
)


@pytest.fixture
def passes_traced_once(monkeypatch):
    """Every function of ``PASS_PARTS`` may be traced at most once in the test."""
    import stickslip_jax.sweep._passes as passes_module
    from stickslip_jax import keep_memory_maps

    # Room for the test's programs, so that ``classify_grid`` does not clear JAX's caches
    # (and trace again) in the middle of the test.
    keep_memory_maps(share=0.5)

    for name in PASS_PARTS:
        counted = eqx.debug.assert_max_traces(getattr(passes_module, name), max_traces=1)
        monkeypatch.setattr(passes_module, name, counted)
