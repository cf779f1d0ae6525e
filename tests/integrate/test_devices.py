"""How many CPU devices jaxgran asks JAX for (`jaxgran.integrate.devices`): the
command line makes one per usable core unless told otherwise; a library import
changes nothing; `use_cpu_devices` opts in, and refuses once JAX has started.
Each case needs a fresh process (the count is fixed when JAX starts its
backends), so they run as subprocesses, side by side; what a sweep sharded
over the devices computes is checked against the same sweep on one device."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.devices import requested_cpu_devices, usable_cores

CORES = usable_cores()

# the command line's start-up, as the console script runs it (main() with no argv),
# on a command that starts no JAX backend itself; then the count JAX ends up with
CLI_START = """
import sys
sys.argv = ["jaxgran", "preset", "fig2"]
from jaxgran.cli import main
code = main()
import jax
print("DEVICES", len(jax.devices("cpu")), code)
"""

# a library user who sets nothing: importing jaxgran leaves JAX's single device
LIBRARY = """
import jaxgran as jg, jax
jax.config.update("jax_enable_x64", True)
jg.presets.fig2()
print("DEVICES", len(jax.devices("cpu")), 0)
"""

# a library user who opts in; JAXGRAN_CPU_DEVICES picks the count when set
OPT_IN = """
import jaxgran as jg, jax
print("DEVICES", jg.use_cpu_devices(), 0)
"""


def clean_env(**extra):
    """The environment of a fresh shell: no device count given to JAX or jaxgran."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAXGRAN_CPU_DEVICES", "JAX_PLATFORMS")}
    return env | extra


def run_all(cases: dict) -> dict:
    """{name: (code, env)} -> {name: (devices, exit code, stderr)}, the subprocesses side by side."""
    procs = {name: subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, env=env)
             for name, (code, env) in cases.items()}
    out = {}
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=300)
        line = [x for x in stdout.splitlines() if x.startswith("DEVICES")]
        out[name] = (int(line[0].split()[1]) if line else None, p.returncode, stderr)
    return out


@pytest.mark.slow  # fresh compiles or processes: ~25-30 s on 2 cores
def test_command_line_defaults_to_one_device_per_core_and_respects_what_it_is_given():
    got = run_all({
        "default": (CLI_START, clean_env()),
        "opt-out": (CLI_START, clean_env(JAXGRAN_CPU_DEVICES="1")),
        "xla flags": (CLI_START, clean_env(XLA_FLAGS="--xla_force_host_platform_device_count=5")),
        "jax env": (CLI_START, clean_env(JAX_NUM_CPU_DEVICES="4")),
        "malformed": (CLI_START, clean_env(JAXGRAN_CPU_DEVICES="lots")),
        "library": (LIBRARY, clean_env()),
        "opt-in, env": (OPT_IN, clean_env(JAXGRAN_CPU_DEVICES="3")),
    })
    want = {"default": CORES, "opt-out": 1, "xla flags": 5, "jax env": 4, "library": 1, "opt-in, env": 3}
    for name, n in want.items():
        assert got[name][:2] == (n, 0), (name, got[name])
    n, code, err = got["malformed"]
    assert n is None and code != 0 and "JAXGRAN_CPU_DEVICES='lots'" in err and "Traceback" not in err, err


def test_requested_cpu_devices(monkeypatch):
    for text, n in (("", None), ("auto", None), (" AUTO ", None), ("1", 1), ("8", 8)):
        monkeypatch.setenv("JAXGRAN_CPU_DEVICES", text)
        assert requested_cpu_devices() == n
    for text in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv("JAXGRAN_CPU_DEVICES", text)
        with pytest.raises(ValueError, match="positive number of CPU devices"):
            requested_cpu_devices()


def test_the_progress_label_says_the_devices():
    from jaxgran.workflows.sweep import _progress_desc

    cpu = jax.devices("cpu")
    one = f"sweep on 1 of {CORES} cpus" if CORES > 1 else "sweep on 1 cpu"
    assert _progress_desc(cpu[:1]) == one
    assert _progress_desc(cpu * 3) == "sweep on 3 cpus"


@pytest.mark.slow  # two command-line sweeps in fresh processes: ~20-40 s on 2 cores
def test_command_line_sweep_shards_over_the_cores_unless_told_not_to(tmp_path):
    args = ["-m", "jaxgran", "sweep", "--preset", "fig2", "--axis", "magnetic_force=0:4:6", "--observable",
            "energy_error", "--t-end", "2e-4", "--save-every", "1e-5", "--dt", "4e-8"]
    outs = {n: tmp_path / f"{n}.npz" for n in ("all", "one")}
    procs = {n: subprocess.Popen([sys.executable, *args, "--out", str(out)], stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True,
                                 env=clean_env(**({"JAXGRAN_CPU_DEVICES": "1"} if n == "one" else {})))
             for n, out in outs.items()}
    for p in procs.values():
        log = p.communicate(timeout=300)[0]
        assert p.returncode == 0, log
    every, one = (jg.load_sweep(outs[n]) for n in ("all", "one"))
    assert every.metadata["devices"] == CORES and one.metadata["devices"] == 1
    np.testing.assert_allclose(every.observables["energy_error"], one.observables["energy_error"],
                               rtol=1e-14, atol=1e-18)


def on_two_devices(code: str) -> str:
    """Run `code` in a fresh Python with two XLA host devices; its stdout (the
    test fails with its stderr if it exits non-zero)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    env.pop("JAX_NUM_CPU_DEVICES", None)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300,
                       check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.slow  # fresh compiles or processes: ~25-30 s on 2 cores
def test_a_single_device_given_is_the_one_used():
    """In a process with two CPU devices, sweep(devices=[the second]) runs its
    chunk there (it had gone to JAX's default device, the first)."""
    code = (
        "import jax, numpy as np\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "import jaxgran as jg\n"
        "dev = jax.devices()[1]\n"
        "s = jg.presets.fig2()\n"
        "res = jg.sweep(s, {'magnetic_force': [1.0, 2.0]}, ['energy_error'], 1e-4, devices=[dev], progress_meter=jg.NoProgressMeter())\n"
        "assert res.metadata['devices'] == 1 and not res.failed.any()\n"
        "cfg = jg.integrate.solve.make_config(s, 1e-4, fields=('energy_error',))\n"
        "fn = jg.workflows.sweep._compiled(jg.workflows.sweep._Plan(cfg, (('e', jg.observe.observables.MaxEnergyError()),), 1), (dev,))\n"
        "vals, c = fn(jg.model.params.stack(s, {'magnetic_force': np.array([1.0])}))\n"
        "print(sorted(d.id for d in c.devices()))\n"
    )
    assert on_two_devices(code).strip().splitlines()[-1] == "[1]"


@pytest.mark.slow  # a fresh process with two devices: ~20 s on 2 cores
def test_the_accuracy_pilot_shards_its_lanes_and_chooses_as_on_one_device():
    """The pilot of sweep(accuracy=) runs its lanes over the sweep's devices
    (padded to a multiple of their count); on one device or two it takes the
    same step from the same estimates, and the lanes get the same values."""
    code = (
        "import jax, json, numpy as np\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "import jaxgran as jg\n"
        "s = jg.presets.fig2()\n"
        "axes = {'magnetic_force': np.linspace(0, 4, 7)}\n"
        "run = lambda d: jg.sweep(s, axes, ['reflected_fraction'], 1e-3, accuracy=1e-3, devices=d, progress_meter=jg.NoProgressMeter())\n"
        "two, one = run(jax.devices()), run(jax.devices()[:1])\n"
        "p2, p1 = two.metadata['accuracy'], one.metadata['accuracy']\n"
        "print('RESULT', json.dumps([two.metadata['devices'], len(p2['lanes']), p2['dt'], p1['dt'], "
        "p2['errors'], p1['errors'], two.observables['reflected_fraction'].tolist(), "
        "one.observables['reflected_fraction'].tolist()]))\n"
    )
    import json

    devices, lanes, dt2, dt1, e2, e1, v2, v1 = json.loads(on_two_devices(code).split("RESULT", 1)[1])
    assert devices == 2 and lanes % 2 == 1  # an odd pilot: one lane of padding
    assert dt2 == dt1
    for k in e1:
        np.testing.assert_allclose(e2[k], e1[k], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(v2, v1, rtol=1e-12, atol=1e-15)


DEVICES = """
import jax
jax.config.update("jax_enable_x64", True)
import jaxgran as jg
assert jg.use_cpu_devices(2) == 2
import jax
assert len(jax.devices()) == 2
r = jg.sweep(jg.presets.fig2(), {"velocity": [0.3, 0.44, 0.5]}, ["energy_error"], 2e-4, progress_meter=jg.NoProgressMeter())
assert r.metadata["devices"] == 2
try:
    jg.use_cpu_devices(3)
except RuntimeError as e:
    assert "already started with 2" in str(e)
else:
    raise AssertionError("no error once JAX has started")
print("devices ok")
"""


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_use_cpu_devices():
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    p = subprocess.run([sys.executable, "-c", DEVICES], capture_output=True, text=True, env=env)
    assert p.returncode == 0 and "devices ok" in p.stdout, p.stdout + p.stderr
