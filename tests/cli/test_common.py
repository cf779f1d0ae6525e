"""`jaxgran.cli.common`, what every command shares: `--out` is checked before any
work (a directory, a file in the way, a read-only directory, given or as the
nearest existing ancestor), a refused run creates no directory, a bad
`--accuracy` and a billion lanes are refused naming the flag and the limit.

The work that a refusal must precede is stubbed to raise (the simulation and the
sweep), so a refusal that came after it fails the test. We run as root, which
ignores file modes: a read-only directory is made to bind either by answering
`os.access` as a non-root user would (jaxgran's check,
`jaxgran.io.files.check_writable`, asks `os.access`) or, where `setpriv` can drop
the capabilities that let root write anywhere, for real in a subprocess."""

import json
import os
import shutil
import subprocess
import sys

import pytest

import jaxgran as jg
from jaxgran.cli import main

T = 2e-4


def test_output_path_checked_before_the_work(tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(SystemExit, match="is a directory"):
        main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(tmp_path / "d.npz")])
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit, match="is a file, not a directory"):
        main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(tmp_path / "f" / "sub" / "x.npz")])


def test_a_refused_run_leaves_no_new_directory(tmp_path):
    # the early check of --out creates nothing: the missing directory is made by the write
    with pytest.raises(SystemExit, match="t_end must be finite"):
        main(["simulate", "--preset", "fig2", "--t-end", "nan", "--out", str(tmp_path / "newdir" / "run.npz")])
    with pytest.raises(SystemExit, match="unknown parameter 'nope'"):
        main(["sweep", "--preset", "fig2", "--axis", "nope=1,2", "--out", str(tmp_path / "newdir" / "s.npz")])
    assert not (tmp_path / "newdir").exists()


@pytest.mark.parametrize("argv, flag", [
    (["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:3:1000000000"], "--axis magnetic_force: NUM"),
    (["threshold", "--preset", "fig2", "--n-coarse", "1000000000"], "n_coarse x lanes"),
    (["optimise", "--preset", "fig2", "--objective", "reflected_fraction", "--param", "magnetic_force=0:3",
      "--out", "o.json", "--starts", "1000000000"], "starts"),
])
def test_a_billion_lanes_is_refused_before_anything_is_built(argv, flag, tmp_path, monkeypatch, capsys):
    # each of these once grew past 6 GB before any message (the probe's cases 2.16, 2.18, 2.19)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        code = main(argv)
        raise SystemExit(code)
    text = str(e.value.code) + capsys.readouterr().err
    assert flag in text and "MEMORY_LIMIT" in text


REPO = os.path.dirname(os.path.dirname(os.path.abspath(jg.__file__)))  # the checkout under test
SWEEP_ARGS = ["sweep", "--preset", "fig2", "--t-end", str(T), "--axis", "magnetic_force=1,2",
              "--observable", "energy_error"]
SIM_ARGS = ["simulate", "--preset", "fig2", "--t-end", str(T)]


def _no_work(monkeypatch):
    """Make the simulation and the sweep raise if they are ever called."""
    import jaxgran.integrate.simulate
    import jaxgran.workflows.sweep

    def ran(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(jaxgran.integrate.simulate, "simulate", ran)
    monkeypatch.setattr(jaxgran.workflows.sweep, "sweep", ran)


def _refusal(argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert isinstance(e.value.code, str), e.value.code  # a message, not a bare status
    return e.value.code


def test_read_only_out_directory_is_refused_before_any_work(tmp_path, monkeypatch):
    """--out in a read-only directory (given, or the nearest existing ancestor
    of a missing one): `error: --out: ...` naming the path and the directory,
    before any simulation (the solve and the sweep raise if called), and
    nothing created there (no file, no temporary, no directory, no sidecar)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    real_access = os.access

    def access(path, mode, *args, **kwargs):  # as for a user other than root: ro is not writable
        if os.path.abspath(path) == str(ro) and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    _no_work(monkeypatch)
    for argv in (SIM_ARGS, SWEEP_ARGS):
        for out in (ro / "out.nc", ro / "out.npz", ro / "new" / "deeper" / "out.nc"):
            msg = _refusal([*argv, "--out", str(out)])
            assert msg.startswith("error: --out: "), msg
            assert repr(str(out)) in msg and repr(str(ro)) in msg and "not a writable directory" in msg, msg
    assert os.listdir(ro) == [] and os.listdir(tmp_path) == ["ro"]


def _setpriv_runs() -> bool:
    """Whether setpriv is here and may drop capabilities from the bounding set
    (whether that binds is checked in the child itself)."""
    if shutil.which("setpriv") is None:
        return False
    probe = subprocess.run(["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--", "true"],
                           capture_output=True, check=False)
    return probe.returncode == 0


_READ_ONLY_CHILD = r"""
import json, os, sys
ro = sys.argv[1]
try:  # the directory really is read-only for this process
    open(os.path.join(ro, "probe"), "w").close()
    print(json.dumps({"binding": False}))
    sys.exit(0)
except PermissionError:
    pass
import jaxgran, jaxgran.integrate.simulate, jaxgran.workflows.sweep
def ran(*args, **kwargs):
    raise AssertionError("the work started before --out was checked")
jaxgran.integrate.simulate.simulate = jaxgran.workflows.sweep.sweep = ran
from jaxgran.cli import main
out = {"binding": True, "file": jaxgran.__file__, "access": os.access(ro, os.W_OK)}
for argv in json.loads(sys.argv[2]):
    try:
        out[argv[0]] = ["returned", main(argv)]
    except SystemExit as e:
        out[argv[0]] = ["exit", str(e.code)]
print(json.dumps(out))
"""


@pytest.mark.slow  # ~4 s: a fresh process imports JAX; the in-process test above is the default one
def test_read_only_out_directory_is_refused_under_real_permissions(tmp_path):
    """The same refusal where the read-only mode really binds: the CLI in a
    subprocess that has lost CAP_DAC_OVERRIDE (setpriv), with the solve and the
    sweep made to raise if called."""
    if not _setpriv_runs():
        pytest.skip("setpriv cannot drop CAP_DAC_OVERRIDE here")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    argvs = [[*SIM_ARGS, "--out", str(ro / "run.nc")], [*SWEEP_ARGS, "--out", str(ro / "new" / "s.nc")]]
    env = dict(os.environ, PYTHONPATH=REPO, JAX_PLATFORMS="cpu")
    p = subprocess.run(["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--", sys.executable, "-c",
                        _READ_ONLY_CHILD, str(ro), json.dumps(argvs)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    if not got["binding"]:
        pytest.skip("setpriv ran, but the read-only directory was still writable")
    assert got["file"] == jg.__file__ and got["access"] is False
    for argv in argvs:
        kind, msg = got[argv[0]]
        assert kind == "exit" and msg.startswith("error: --out: "), got
        assert repr(argv[-1]) in msg and repr(str(ro)) in msg and "not a writable directory" in msg, msg
    assert os.listdir(ro) == []


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:4", "--accuracy", "1e-4", "--dt", "1e-7"],
     "--dt: give dt= or accuracy=, not both"),
    (["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:4", "--accuracy", "-1"], "--accuracy"),
    (["simulate", "--preset", "fig2", "--accuracy", "nan"], "--accuracy"),
    (["fit", "--preset", "fig2", "--data", "x.csv", "--param", "ptfe.E=1e9:2e9", "--accuracy", "0"], "--accuracy"),
])
def test_cli_refuses_a_bad_accuracy_before_any_work(argv, message, tmp_path, monkeypatch, capsys):
    from jaxgran.cli import main

    monkeypatch.chdir(tmp_path)
    if argv[0] == "fit":
        (tmp_path / "x.csv").write_text("t,steel:8\n0,0\n1e-6,1\n2e-6,0\n")
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert message in str(e.value.code)
    assert not list(tmp_path.glob("*.nc")) and not list(tmp_path.glob("*.npz"))
