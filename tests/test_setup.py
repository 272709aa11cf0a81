"""The package's JAX setup at import: one CPU device per core, each small while loop as
one kernel, the opt-outs, the warning when JAX started first, and the persistent
compilation cache (fresh processes); the XLA options of the sweep's programs; the
process's memory maps kept below their limit."""

import json
import mmap
import os
import subprocess
import sys
import warnings
from pathlib import Path

import jax
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import _setup
from stickslip_jax._setup import available_cores

CORES = available_cores()


def _run(code: str, **env) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    base |= {"JAX_PLATFORMS": "cpu", **env}
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", code], env=base, capture_output=True, text=True
    )


def _only(monkeypatch, names, env: dict) -> None:
    """In this process: the variables ``names`` unset, then ``env`` set."""
    for name in names:
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)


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


@pytest.mark.parametrize("expected", [1, 3])
def test_a_count_set_in_jax_before_the_import_is_kept(expected):
    first = f"import jax; jax.config.update('jax_num_cpu_devices', {expected}); "
    run = _run(first + "import stickslip_jax; print(jax.local_device_count())")
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) == expected


def test_bad_setting_is_an_error():
    run = _run(COUNT, STICKSLIP_JAX_CPU_DEVICES="many")
    assert run.returncode != 0 and "STICKSLIP_JAX_CPU_DEVICES" in run.stderr


#: A fresh process that starts JAX before importing the package, recording the warnings
#: of the import: prints their number, then the first one's message.
JAX_FIRST = (
    "import warnings, jax.numpy as jnp; jnp.ones(1)\n"
    "with warnings.catch_warnings(record=True) as w:\n"
    "    warnings.simplefilter('always')\n"
    "    import stickslip_jax\n"
    "print(len(w)); print(w[0].message)"
)


@pytest.mark.skipif(CORES < 2, reason="one core: one device is all there is")
def test_warning_when_jax_started_first():
    code = JAX_FIRST
    run = _run(code)
    assert run.returncode == 0, run.stderr
    count, message = run.stdout.split("\n", 1)
    assert int(count) == 1  # one warning for all that was missed
    assert f'jax.config.update("jax_num_cpu_devices", {CORES})' in message
    assert "kernel by kernel" in message


#: A fresh process: the package's XLA flags, and whether a small ``while_loop``
#: (8 KB per iteration) is compiled as one kernel (XLA tags it ``xla_cpu_small_call``).
LOOPS = (
    "import os, stickslip_jax, jax, jax.numpy as jnp\n"
    "body = lambda i, x: jnp.sin(x) + x * x\n"
    "f = jax.jit(lambda x: jax.lax.fori_loop(0, 10, body, x))\n"
    "print('xla_cpu_small_call' in f.lower(jnp.ones(1000)).compile().as_text())\n"
    "print(os.environ.get('XLA_FLAGS', ''))"
)


LOOP_FLAG = f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={2**24}"


def test_each_step_loop_is_one_kernel_by_default():
    run = _run(LOOPS)
    assert run.returncode == 0, run.stderr
    one_kernel, flags = run.stdout.splitlines()
    assert one_kernel == "True"
    assert flags == LOOP_FLAG


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({}, LOOP_FLAG),
        ({"STICKSLIP_JAX_LOOP_KERNELS": "off"}, None),
        ({"XLA_FLAGS": "--xla_backend_extra_options=xla_cpu_enable_fast_math=true"}, None),
        ({"XLA_FLAGS": "--xla_cpu_use_thunk_runtime=true"}, LOOP_FLAG),
    ],
)
def test_loop_kernel_flag_from_the_environment(monkeypatch, env, expected):
    _only(monkeypatch, ("STICKSLIP_JAX_LOOP_KERNELS", "XLA_FLAGS"), env)
    assert _setup.loop_kernel_flag() == expected


@pytest.mark.parametrize(
    "env",
    [
        {"STICKSLIP_JAX_LOOP_KERNELS": "off"},
        # The user's own backend options are kept as they are.
        {"XLA_FLAGS": "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"},
    ],
)
def test_loop_kernels_left_to_the_user(env):
    run = _run(LOOPS, **env)
    assert run.returncode == 0, run.stderr
    one_kernel, *flags = run.stdout.splitlines()
    assert one_kernel == "False"
    assert (flags[0] if flags else "") == env.get("XLA_FLAGS", "")


def test_loop_kernels_bad_setting_is_an_error():
    run = _run(LOOPS, STICKSLIP_JAX_LOOP_KERNELS="maybe")
    assert run.returncode != 0 and "STICKSLIP_JAX_LOOP_KERNELS" in run.stderr


def test_warning_when_jax_started_first_without_loop_kernels():
    code = JAX_FIRST
    # One device asked for, so the warning is about the loops alone.
    run = _run(code, STICKSLIP_JAX_CPU_DEVICES="1")
    assert run.returncode == 0, run.stderr
    count, message = run.stdout.split("\n", 1)
    assert int(count) == 1
    assert "kernel by kernel" in message and "cores" not in message
    quiet = _run(
        code.replace("w[0].message", "'-'"),
        STICKSLIP_JAX_CPU_DEVICES="1",
        STICKSLIP_JAX_LOOP_KERNELS="off",
    )
    assert quiet.returncode == 0, quiet.stderr
    assert int(quiet.stdout.split()[0]) == 0


def test_compilation_cache(tmp_path):
    code = "import stickslip_jax, jax; print(jax.config.jax_compilation_cache_dir)"
    run = _run(code, STICKSLIP_JAX_COMPILATION_CACHE=str(tmp_path / "c"))
    assert run.stdout.strip() == str(tmp_path / "c") and (tmp_path / "c").is_dir()
    assert _run(code, STICKSLIP_JAX_COMPILATION_CACHE="off").stdout.strip() == "None"
    mine = _run(code, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "mine"))
    assert mine.stdout.strip() == str(tmp_path / "mine")


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({}, {"xla_cpu_prefer_vector_width": "512"}),
        ({"STICKSLIP_JAX_VECTOR_WIDTH": "256"}, {"xla_cpu_prefer_vector_width": "256"}),
        ({"STICKSLIP_JAX_VECTOR_WIDTH": "off"}, {}),
        # The user's own XLA flag is kept (no option overrides it).
        ({"XLA_FLAGS": "--xla_cpu_prefer_vector_width=128"}, {}),
    ],
)
def test_compiler_options_from_the_environment(monkeypatch, env, expected):
    _only(monkeypatch, ("STICKSLIP_JAX_VECTOR_WIDTH", "XLA_FLAGS"), env)
    assert _setup.compiler_options() == expected


def test_compiler_options_reject_a_bad_width(monkeypatch):
    monkeypatch.setenv("STICKSLIP_JAX_VECTOR_WIDTH", "wide")
    with pytest.raises(ValueError, match="STICKSLIP_JAX_VECTOR_WIDTH"):
        _setup.compiler_options()


def test_compiler_options_only_for_cpu_devices():
    class Accelerator:
        platform = "gpu"

    assert _setup.compiler_options_for(jax.devices("cpu")) == _setup.COMPILER_OPTIONS
    assert _setup.compiler_options_for([Accelerator()]) == {}
    assert _setup.compiler_options_for([jax.devices("cpu")[0], Accelerator()]) == {}


#: A fresh process that records the XLA options every program is compiled with (or
#: looked up with in the persistent compilation cache, whose key includes them), runs a
#: small sweep in one form (``QUEUE``: queued or in chunks) and prints the options and
#: results.
_RECORD = """
import json, jax._src.compiler as c
seen = []
compile_ = c.compile_or_get_cached
def record(backend, module, devices, options, *args, **kwargs):
    name = str(module.operation.attributes["sym_name"]).strip('"')
    seen.append((name, dict(options.env_option_overrides)))
    return compile_(backend, module, devices, options, *args, **kwargs)
c.compile_or_get_cached = record
import stickslip_jax as ss
grid = dict(v0=[0.5, 1.5, 2.5], T01=[10.0, 30.0], T02=19.62, t_end=30.0, t_transient=15.0)
ds = ss.classify_grid(**grid, execution=ss.Execution(queue=QUEUE))
passes = ("jit__program", "jit_nominal_batch", "jit_twin_batch")
widths = {n: o.get("xla_cpu_prefer_vector_width", "") for n, o in seen if n in passes}
print(json.dumps({"widths": widths, **{
    name: ds[name].values.tolist() for name in ("amplitude", "stick_class", "chaotic")}}))
"""

#: The programs of each form: the queue's sharded program, the chunks' two passes.
_PROGRAMS = {"queued": {"jit__program"}, "chunks": {"jit_nominal_batch", "jit_twin_batch"}}


@pytest.mark.parametrize("form", ["queued", pytest.param("chunks", marks=pytest.mark.slow)])
def test_sweeps_compile_with_the_options_and_agree_without_them(form):
    # With the compilation cache as a user has it: a program another test (or an
    # earlier run) compiled with the same options is read back, not compiled again.
    code = _RECORD.replace("QUEUE", str(form == "queued"))
    runs = {width: _run(code, STICKSLIP_JAX_VECTOR_WIDTH=width) for width in ("512", "off")}
    out = {}
    for width, run in runs.items():
        assert run.returncode == 0, run.stderr
        out[width] = json.loads(run.stdout.strip().splitlines()[-1])
    # The form's programs were compiled with the option, and without it when it is off.
    assert out["512"]["widths"] == dict.fromkeys(_PROGRAMS[form], "512")
    assert out["off"]["widths"] == dict.fromkeys(_PROGRAMS[form], "")
    # The same results at the regular points (bit for bit on this machine, section W;
    # a chaotic point's values depend on the last bits, which another CPU may round
    # differently with either width).
    wide, narrow = (
        {k: np.asarray(v) for k, v in out[w].items() if k != "widths"} for w in ("512", "off")
    )
    regular = ~(wide["chaotic"] > 0).any(-1) & ~(narrow["chaotic"] > 0).any(-1)
    assert regular.sum() >= 3
    np.testing.assert_array_equal(wide["stick_class"][regular], narrow["stick_class"][regular])
    np.testing.assert_allclose(wide["amplitude"][regular], narrow["amplitude"][regular], rtol=1e-9)


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="Linux only")
def test_memory_maps_counts_the_process_maps():
    # A new mapping with its own protection is one more map of the process.
    used, limit = _setup.memory_maps()
    assert 0 < used < limit
    with mmap.mmap(-1, 3 * mmap.PAGESIZE, prot=mmap.PROT_READ):
        more, _ = _setup.memory_maps()
        assert more >= used + 1


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="Linux only")
def test_keep_memory_maps_clears_jax_caches_near_the_limit(monkeypatch):
    # Above the share of the limit JAX's caches are cleared (a jitted function is traced
    # again), with one warning; below it nothing happens.
    monkeypatch.setattr(_setup, "_warned_maps", False)
    traces = []

    @jax.jit
    def f(x):
        traces.append(1)
        return x + 1

    f(1.0)
    assert not ss.keep_memory_maps(share=1.0)
    f(1.0)
    assert len(traces) == 1
    with pytest.warns(ss.MemoryMapWarning, match="vm.max_map_count"):
        assert ss.keep_memory_maps(share=0.0)
    f(1.0)
    assert len(traces) == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ss.keep_memory_maps(share=0.0)  # cleared again, warned only once


@pytest.mark.parametrize("share", [1.5, -0.1, "half", True])
def test_keep_memory_maps_rejects_a_bad_share(share):
    with pytest.raises(ValueError, match="`share`"):
        ss.keep_memory_maps(share=share)
