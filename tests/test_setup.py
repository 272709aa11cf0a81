"""The package's JAX setup at import: one CPU device per core, the opt-outs, the warning
when JAX started first, and the persistent compilation cache (fresh processes)."""

import os
import subprocess
import sys

import pytest

from stickslip_jax._setup import available_cores

CORES = available_cores()


def _run(code: str, **env) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    base |= {"JAX_PLATFORMS": "cpu", **env}
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", code], env=base, capture_output=True, text=True
    )


COUNT = "import stickslip_jax, jax; print(jax.local_device_count())"


def test_one_cpu_device_per_core_by_default():
    run = _run(COUNT)
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) == CORES


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"STICKSLIP_JAX_CPU_DEVICES": "off"}, 1),
        ({"STICKSLIP_JAX_CPU_DEVICES": "1"}, 1),
        ({"STICKSLIP_JAX_CPU_DEVICES": "3"}, 3),
        ({"XLA_FLAGS": "--xla_force_host_platform_device_count=3"}, 3),
    ],
)
def test_the_user_chooses(env, expected):
    run = _run(COUNT, **env)
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) == expected
    # A count set in JAX before the import is kept too.
    first = f"import jax; jax.config.update('jax_num_cpu_devices', {expected}); "
    run = _run(first + "import stickslip_jax; print(jax.local_device_count())")
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) == expected


def test_bad_setting_is_an_error():
    run = _run(COUNT, STICKSLIP_JAX_CPU_DEVICES="many")
    assert run.returncode != 0 and "STICKSLIP_JAX_CPU_DEVICES" in run.stderr


@pytest.mark.skipif(CORES < 2, reason="one core: one device is all there is")
def test_warning_when_jax_started_first():
    code = (
        "import warnings, jax.numpy as jnp; jnp.ones(1)\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    import stickslip_jax\n"
        "print(len(w)); print(w[0].message)"
    )
    run = _run(code)
    assert run.returncode == 0, run.stderr
    count, message = run.stdout.split("\n", 1)
    assert int(count) == 1
    assert f'jax.config.update("jax_num_cpu_devices", {CORES})' in message


def test_compilation_cache(tmp_path):
    code = "import stickslip_jax, jax; print(jax.config.jax_compilation_cache_dir)"
    run = _run(code, STICKSLIP_JAX_COMPILATION_CACHE=str(tmp_path / "c"))
    assert run.stdout.strip() == str(tmp_path / "c") and (tmp_path / "c").is_dir()
    assert _run(code, STICKSLIP_JAX_COMPILATION_CACHE="off").stdout.strip() == "None"
    mine = _run(code, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "mine"))
    assert mine.stdout.strip() == str(tmp_path / "mine")
