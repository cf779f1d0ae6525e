"""`jaxgran plot` (`jaxgran.cli.plot`): the format is the one the output's
extension names (checked by the file's magic bytes), an unknown extension or none
is refused before anything is read or written, and foreign, empty or truncated
files are refused saying what was expected."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main
from jaxgran.io.results import save_solution
from jaxgran.workflows.sweep import SweepResult

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def saved(tmp_path_factory, fig2_run):
    """A small saved sweep (reflected fraction over preload x velocity, with
    the units a real sweep records: the registry's and the parameters') and a
    saved single run (the fig2 run), in their own folder."""
    d = tmp_path_factory.mktemp("plot")
    setup = jg.presets.fig2()
    units = {a: jg.model.params.resolve(setup, a).unit for a in ("magnetic_force", "velocity")}
    units["reflected_fraction"] = jg.observe.observables.REGISTRY["reflected_fraction"].unit
    F, v = np.array([0.0, 1.0, 2.38]), np.array([0.3, 0.44])
    res = SweepResult(axes=("magnetic_force", "velocity"), coords={"magnetic_force": F, "velocity": v},
                      grid="product", observables={"reflected_fraction": 0.1 + 0.2 * F[:, None] - 0.2 * v[None, :]},
                      result=np.zeros((3, 2), dtype=int), units=units, timings={}, metadata={})
    res.save(d / "sweep.npz")
    save_solution(d / "run.npz", fig2_run)
    return d


HEADS = {".png": PNG, ".pdf": b"%PDF", ".svg": b"<?xml"}


@pytest.mark.parametrize("kind", ["sweep", "run"])
def test_plot_writes_the_format_its_name_says(saved, tmp_path, kind, capsys):
    """`jaxgran plot --out map.pdf` writes a PDF (it wrote a PNG), .svg an SVG,
    .png a PNG, each only under the name given."""
    src = saved / f"{kind}.npz"
    for ext, head in HEADS.items():
        out = tmp_path / f"map{ext}"
        assert main(["plot", str(src), "--out", str(out)]) == 0
        assert out.read_bytes().startswith(head), ext
        assert f"wrote {out}" in capsys.readouterr().out
    assert b"<svg" in (tmp_path / "map.svg").read_bytes()[:2000]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.pdf", "map.png", "map.svg"]


@pytest.mark.parametrize("kind", ["sweep", "run"])
@pytest.mark.parametrize("bad", ["p8", "map.gif"])
def test_plot_refuses_an_unknown_extension(saved, tmp_path, kind, bad):
    """`--out p8` wrote p8.png; an unknown extension or none is refused with a
    message that names --out and the formats, and nothing is written."""
    with pytest.raises(SystemExit, match=r"--out.*\.png.*\.pdf.*\.svg") as e:
        main(["plot", str(saved / f"{kind}.npz"), "--out", str(tmp_path / bad)])
    assert bad in str(e.value)
    assert list(tmp_path.iterdir()) == []


T = 2e-4


def test_plot_a_run_and_refuse_foreign_files(tmp_path, capsys):
    """`jaxgran plot` draws a run's gauge traces (.npz or .nc), and says what
    a foreign, empty or truncated file is and what it expected."""
    for ext in (".npz", ".nc"):
        run = tmp_path / f"run{ext}"
        assert main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(run)]) == 0
        png = tmp_path / f"run{ext}.png"
        assert main(["plot", str(run), "--out", str(png)]) == 0
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name, content in (("empty.npz", b""), ("cut.nc", b"\x89HDF\r\n"), ("notes.npz", b"hello")):
        f = tmp_path / name
        f.write_bytes(content)
        with pytest.raises(SystemExit, match=f"{name}: .*expected a jaxgran sweep or run"):
            main(["plot", str(f)])
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.arange(3))
    with pytest.raises(SystemExit, match="neither a jaxgran sweep nor a run"):
        main(["plot", str(foreign)])
