"""The command line's exported programs (issue 26; `jaxgran.integrate.exported`):
a warm `jaxgran simulate` calls the solve's kept `jax.export` program instead
of tracing it, with the same bits as a traced run.

The CLI runs are fresh processes (what a later process reads is the point),
with the test session's cache variables removed and XDG_CACHE_HOME in a
temporary directory, so the user's own cache is never touched."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgran.integrate import exported

pytest.importorskip("flatbuffers")  # jax.export's serialisation; without it the CLI traces, as before

T_END = "1e-5"


def _simulate(tmp_path, out, *flags, t_end=T_END, **env):
    """`jaxgran simulate --preset fig2` in a fresh process; its .npz, loaded."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXGRAN_CACHE"))}
    clean.update(XDG_CACHE_HOME=str(tmp_path / "xdg"), **env)
    args = [sys.executable, "-m", "jaxgran", "simulate", "--preset", "fig2", "--t-end", t_end, "--out", str(out),
            *flags]
    done = subprocess.run(args, check=False, capture_output=True, text=True, env=clean, timeout=300)
    assert done.returncode == 0, done.stderr
    return np.load(out)


def _kept(where):
    """The exported programs kept under the cache directory `where`: {name: (size, mtime_ns)}."""
    d = os.path.join(where, exported.SUBDIR)
    names = sorted(os.listdir(d)) if os.path.isdir(d) else []
    return {n: (os.stat(os.path.join(d, n)).st_size, os.stat(os.path.join(d, n)).st_mtime_ns) for n in names}


def _same(a, b):
    return set(a.files) == set(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)


@pytest.mark.slow  # three CLI processes, two compiles (~8 s on 2 cores)
def test_warm_runs_call_the_kept_program_with_the_bits_of_a_traced_run(tmp_path):
    where = str(tmp_path / "cache")
    plain = _simulate(tmp_path, tmp_path / "plain.npz", "--no-cache")
    first = _simulate(tmp_path, tmp_path / "a.npz", "--cache-dir", where)
    kept = _kept(where)
    assert len(kept) == 1 and all(n.endswith(".jaxexp") for n in kept), kept
    second = _simulate(tmp_path, tmp_path / "b.npz", "--cache-dir", where)
    assert _kept(where) == kept  # read, not written again
    assert _same(plain, first) and _same(plain, second)


@pytest.mark.slow  # two CLI processes, two compiles
def test_another_program_gets_its_own_file(tmp_path):
    where = str(tmp_path / "cache")
    _simulate(tmp_path, tmp_path / "a.npz", JAXGRAN_CACHE_DIR=where)
    _simulate(tmp_path, tmp_path / "b.npz", t_end="2e-5", JAXGRAN_CACHE_DIR=where)
    assert len(_kept(where)) == 2


@pytest.mark.slow  # three CLI processes, two compiles
def test_a_truncated_file_is_ignored_and_replaced(tmp_path):
    where = str(tmp_path / "cache")
    good = _simulate(tmp_path, tmp_path / "a.npz", "--cache-dir", where)
    (name, (size, _)), = _kept(where).items()
    path = os.path.join(where, exported.SUBDIR, name)
    with open(path, "r+b") as f:
        f.truncate(size // 2)
    again = _simulate(tmp_path, tmp_path / "b.npz", "--cache-dir", where)
    assert _same(good, again)
    assert _kept(where)[name][0] == size  # written afresh
    assert _same(good, _simulate(tmp_path, tmp_path / "c.npz", "--cache-dir", where))


@pytest.mark.slow  # two CLI processes, two compiles
def test_no_cache_and_off_keep_nothing(tmp_path):
    _simulate(tmp_path, tmp_path / "a.npz", "--no-cache")
    _simulate(tmp_path, tmp_path / "b.npz", JAXGRAN_CACHE_DIR="off")
    assert not os.path.exists(tmp_path / "xdg")


def _double(x, scale):
    return {"y": x["a"] * scale}


def test_call_is_off_unless_used(tmp_path):
    exported.use(None)
    assert exported.call(_double, {"a": jnp.ones(3)}, 2.0, traced=lambda: "traced", name="double") == "traced"


def test_call_keeps_reads_and_replaces_a_program(tmp_path):
    args = {"a": jnp.arange(3.0)}
    try:
        exported.use(tmp_path)
        first = exported.call(_double, args, 2.0, traced=lambda: pytest.fail("traced"), name="double")
        (name,) = os.listdir(tmp_path / exported.SUBDIR)
        (tmp_path / exported.SUBDIR / name).write_bytes(b"not a program")
        second = exported.call(_double, args, 2.0, traced=lambda: pytest.fail("traced"), name="double")
        third = exported.call(_double, args, 3.0, traced=lambda: pytest.fail("traced"), name="double")
    finally:
        exported.use(None)
    assert np.array_equal(first["y"], [0.0, 2.0, 4.0]) and np.array_equal(second["y"], first["y"])
    assert np.array_equal(third["y"], [0.0, 3.0, 6.0])
    assert len(os.listdir(tmp_path / exported.SUBDIR)) == 2  # the static argument is in the key
    assert (tmp_path / exported.SUBDIR / name).read_bytes() != b"not a program"


def _with_callback(x, _):
    jax.debug.callback(lambda v: None, x["a"])
    return {"y": x["a"] + 1.0}


def test_a_program_export_refuses_is_traced(tmp_path):
    try:
        exported.use(tmp_path)
        got = exported.call(_with_callback, {"a": jnp.ones(2)}, None, traced=lambda: "traced", name="cb")
    finally:
        exported.use(None)
    assert got == "traced"


def test_a_kept_program_has_the_mode_open_gives(tmp_path):
    """0666 less the umask, as the project's other files (a temporary file from
    mkstemp would stay 0600), and no temporary file is left beside it."""
    old = os.umask(0o027)
    try:
        exported.use(tmp_path)
        exported.call(_double, {"a": jnp.ones(2)}, 5.0, traced=lambda: pytest.fail("traced"), name="double")
    finally:
        exported.use(None)
        os.umask(old)
    (name,) = os.listdir(tmp_path / exported.SUBDIR)
    assert name.endswith(".jaxexp")
    assert os.stat(tmp_path / exported.SUBDIR / name).st_mode & 0o777 == 0o640


def test_a_transformed_call_is_traced_and_differentiates(tmp_path):
    """Inside grad (or jit, vmap, jvp) the arguments are tracers: the ordinary
    call, which has derivative rules (the exported program has none)."""
    def f(a):
        return exported.call(_double, {"a": a}, 3.0, traced=lambda: _double({"a": a}, 3.0), name="double")["y"].sum()

    try:
        exported.use(tmp_path)
        g = jax.grad(f)(jnp.ones(2))
    finally:
        exported.use(None)
    assert np.array_equal(g, [3.0, 3.0]) and not os.path.exists(tmp_path / exported.SUBDIR)


def test_a_second_call_in_the_process_reuses_the_loaded_program(tmp_path, monkeypatch):
    """A process that calls the same program again (`jaxgran reproduce` runs
    many simulations) neither reads, deserialises nor exports it again: the
    jitted call of the first is reused while the file is unchanged."""
    args = {"a": jnp.arange(3.0)}
    try:
        exported.use(tmp_path)
        first = exported.call(_double, args, 7.0, traced=lambda: pytest.fail("traced"), name="double")
        monkeypatch.setattr(exported, "_load", lambda path: pytest.fail("read again"))
        monkeypatch.setattr(exported.jax.export, "export", lambda *a, **k: pytest.fail("exported again"))
        second = exported.call(_double, {"a": jnp.arange(3.0) + 1.0}, 7.0, traced=lambda: pytest.fail("traced"),
                               name="double")
    finally:
        exported.use(None)
    assert np.array_equal(first["y"], [0.0, 7.0, 14.0]) and np.array_equal(second["y"], [7.0, 14.0, 21.0])
