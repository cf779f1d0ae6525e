"""The persistent compilation cache of the command line and of
`jg.enable_compilation_cache` (issue 26, item 2; `jaxgran.integrate.cache`).

Each CLI run is a fresh process (the cache is what a later process reads),
with the test session's JAX_COMPILATION_CACHE_DIR removed and XDG_CACHE_HOME
in a temporary directory, so the user's own cache is never touched. The hit is
read from JAX's monitoring events in that process, not from its speed."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate import cache

#: `jaxgran ARGS` as the program (`main()` with sys.argv), JAX's cache events counted.
PROBE = r"""
import collections, json, sys
from jax import monitoring
events = collections.Counter()
monitoring.register_event_listener(lambda event, **kw: events.update([event]))
from jaxgran.cli.app import main
sys.argv = ["jaxgran", *sys.argv[1:]]
status = main()
print("PROBE " + json.dumps({"status": status, **events}))
"""

T_END = "1e-5"


def _env(tmp_path, **extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXGRAN_CACHE"))}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    env.update(extra)
    return env


def _run(tmp_path, out, *flags, **env):
    args = [sys.executable, "-c", PROBE, "simulate", "--preset", "fig2", "--t-end", T_END, "--out", str(out), *flags]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path, **env))


def _result(proc):
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    return json.loads(next(line for line in stdout.splitlines() if line.startswith("PROBE "))[6:])


def _files(path):
    return sorted(os.listdir(path)) if os.path.isdir(path) else []


@pytest.mark.slow  # a few compiled programs (~4-8 s on 2 cores): run by .ci/run after the default suite
def test_the_cli_keeps_its_programs_where_the_env_var_says_and_a_second_run_reads_them(tmp_path):
    where = tmp_path / "env-cache"
    first = _result(_run(tmp_path, tmp_path / "a.npz", JAXGRAN_CACHE_DIR=str(where)))
    assert first["/jax/compilation_cache/cache_misses"] >= 1
    names = _files(where)
    assert any(n.startswith("jit_solve_setup-") and n.endswith("-cache") for n in names), names
    assert _files(tmp_path / "xdg") == []  # not the default directory
    second = _result(_run(tmp_path, tmp_path / "b.npz", JAXGRAN_CACHE_DIR=str(where)))
    assert second.get("/jax/compilation_cache/cache_misses", 0) == 0, second
    assert second["/jax/compilation_cache/cache_hits"] >= 1
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert set(a.files) == set(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)


@pytest.mark.slow
def test_off_keeps_nothing(tmp_path):
    got = _result(_run(tmp_path, tmp_path / "a.npz", JAXGRAN_CACHE_DIR="off"))
    assert got.get("/jax/compilation_cache/tasks_using_cache", 0) == 0, got
    assert _files(tmp_path / "xdg") == []


@pytest.mark.slow
def test_default_directory_no_cache_flag_and_cache_dir_flag(tmp_path):
    _result(_run(tmp_path, tmp_path / "a.npz"))
    assert any(n.startswith("jit_solve_setup-") for n in _files(tmp_path / "xdg" / "jaxgran" / "xla"))
    got = _result(_run(tmp_path, tmp_path / "b.npz", "--no-cache", JAXGRAN_CACHE_DIR=str(tmp_path / "env")))
    assert got.get("/jax/compilation_cache/tasks_using_cache", 0) == 0 and _files(tmp_path / "env") == []
    _result(_run(tmp_path, tmp_path / "c.npz", "--cache-dir", str(tmp_path / "flag"),
                 JAXGRAN_CACHE_DIR=str(tmp_path / "env")))
    assert _files(tmp_path / "flag") and _files(tmp_path / "env") == []  # the flag wins over the variable


@pytest.mark.slow
def test_two_cli_processes_at_once_share_a_fresh_cache(tmp_path):
    where = str(tmp_path / "shared")
    procs = [_run(tmp_path, tmp_path / f"{i}.npz", JAXGRAN_CACHE_DIR=where) for i in range(2)]
    for p in procs:
        _result(p)
    a, b = np.load(tmp_path / "0.npz"), np.load(tmp_path / "1.npz")
    assert set(a.files) == set(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    assert any(n.startswith("jit_solve_setup-") for n in _files(where))
    third = _result(_run(tmp_path, tmp_path / "2.npz", JAXGRAN_CACHE_DIR=where))  # what they wrote is readable
    assert third.get("/jax/compilation_cache/cache_misses", 0) == 0, third


def test_a_cache_path_that_is_a_file_is_refused_naming_it(tmp_path, monkeypatch):
    from jaxgran.cli.app import main

    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="path .* is a file"):
        jg.enable_compilation_cache(f)
    with pytest.raises(SystemExit, match="--cache-dir .* is a file"):
        main(["simulate", "--preset", "fig2", "--cache-dir", str(f), "--out", str(tmp_path / "q.npz")])
    monkeypatch.setenv(cache.CACHE_ENV, str(f))
    with pytest.raises(ValueError, match="JAXGRAN_CACHE_DIR .* is a file"):
        jg.enable_compilation_cache()
    with pytest.raises(ValueError, match="max_size"):
        jg.enable_compilation_cache(tmp_path / "d", max_size=1.5)
    assert not (tmp_path / "q.npz").exists()


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_cache_directory_is_refused(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(ValueError, match="not writable"):
            jg.enable_compilation_cache(d)
    finally:
        d.chmod(0o700)


def test_cache_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.delenv(cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir(tmp_path / "given") == str(tmp_path / "given")
    assert cache.cache_dir() == str(tmp_path / "jax")
    assert cache.cache_dir(jax_env=False) == str(tmp_path / "xdg" / "jaxgran" / "xla")
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "env"))
    assert cache.cache_dir() == str(tmp_path / "env")
    monkeypatch.setenv(cache.CACHE_ENV, "OFF")
    assert cache.cache_dir() is None and jg.enable_compilation_cache() is None


@pytest.fixture
def restored_jax_cache():
    """This session's cache settings, given back after the test (it moves them)."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    names = ("jax_enable_compilation_cache", "jax_compilation_cache_dir", "jax_compilation_cache_max_size",
             "jax_persistent_cache_min_compile_time_secs")
    kept = {n: getattr(jax.config, n) for n in names}
    overridden = dict(cache._OVERRIDDEN)
    yield
    for n, v in kept.items():
        jax.config.update(n, v)
    cache._OVERRIDDEN.clear()
    cache._OVERRIDDEN.update(overridden)
    cc.reset_cache()


def test_enable_sets_the_bound_on_its_own_directories_and_leaves_jaxs_own_alone(tmp_path, monkeypatch,
                                                                               restored_jax_cache):
    import jax

    monkeypatch.delenv(cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    jax.config.update("jax_compilation_cache_max_size", -1)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)  # JAX's default (the tests set 0)
    assert jg.enable_compilation_cache() == str(tmp_path / "jax")
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
    assert jax.config.jax_compilation_cache_max_size == -1  # JAX's own directory: JAX's own settings
    assert jg.enable_compilation_cache(tmp_path / "own", max_size=1 << 20) == str(tmp_path / "own")
    assert jax.config.jax_compilation_cache_max_size == 1 << 20
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0
    # and back to JAX's own directory: JAX's settings as they were, not the bound of ours (a bounded process
    # fails on the entries an unbounded one wrote, and then on every later write to that directory)
    assert jg.enable_compilation_cache(tmp_path / "own2", max_size=1 << 20) == str(tmp_path / "own2")
    assert jg.enable_compilation_cache() == str(tmp_path / "jax")
    assert jax.config.jax_compilation_cache_max_size == -1
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 1.0  # as set before the first of ours
    jg.disable_compilation_cache()
    assert not jax.config.jax_enable_compilation_cache
