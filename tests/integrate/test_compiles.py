"""The XLA programs a first `simulate` compiles (issue 26, item 1): the set-up is
built, checked and stepped on the host, so what compiles is the solve and a
short, known list of helpers, not ~60 eager operations.

Counted in a fresh subprocess with the persistent compilation cache off (the
test session's cache, and this process's earlier compiles, would hide them),
by a listener on JAX's backend-compile event (`jax.monitoring`)."""

import json
import os
import subprocess
import sys

COUNT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_enable_compilation_cache", False)
from jax import monitoring
from jax._src import dispatch
names = []
def listen(event, duration, fun_name=None, **kwargs):
    if event == dispatch.BACKEND_COMPILE_EVENT:
        names.append(fun_name)
monitoring.register_event_duration_secs_listener(listen)
import jaxgran as jg
setup = jg.presets.fig2()
built = list(names)
jg.simulate(setup, 1e-4)
print(json.dumps({"build": built, "simulate": names[len(built):]}))
"""

#: What a first simulate compiles: the solve; the default step's one program
#: (`jaxgran.integrate.stepping._frequency_max`); and two that diffrax's
#: solve compiles while it is traced (equinox's enum comparison of the
#: concrete initial result: `is_okay(state.result)`), not jaxgran's own.
EXPECTED = ["jit(_frequency_max)", "jit(convert_element_type)", "jit(bitwise_or)", "jit(solve_setup)"]


def _compiles():
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    out = subprocess.run([sys.executable, "-c", COUNT], check=False, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_first_simulate_compiles_only_the_solve_and_its_listed_helpers():
    got = _compiles()
    assert got["build"] == [], f"building the preset compiled {got['build']}"
    assert sorted(got["simulate"]) == sorted(EXPECTED), got["simulate"]
