"""Worker for tests/workflows/test_sweep.py: one of N processes of a jax.distributed sweep on
loopback (CPU collectives through gloo). Usage: worker.py PORT N ID OUT."""

import sys

import jax

port, n, pid, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
jax.config.update("jax_cpu_collectives_implementation", "gloo")
jax.config.update("jax_enable_x64", True)
jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=n, process_id=pid,
                           local_device_ids=[0])

import numpy as np  # noqa: E402

import jaxgran as jg  # noqa: E402

assert jax.process_count() == n
res = jg.sweep(jg.presets.fig2(), {"magnetic_force": np.linspace(0.0, 4.0, 5)},
               ["peak_gauge_ptfe4", "energy_error"], 3e-4, save_every=5e-6, dt=4e-8, progress_meter=jg.NoProgressMeter())
if pid == 0:
    res.save(out)
jax.distributed.shutdown()
