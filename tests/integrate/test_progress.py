"""`jaxgran.integrate.progress`, the progress meters: a long simulation shows a
bar on stderr when asked (and the bar changes no number: the same bits as a
quiet run), none when not; on a real pseudo-terminal of size 0 x 0 the bar is
drawn 80 columns wide."""

import numpy as np
import pytest

import jaxgran as jg


@pytest.mark.slow  # three compiles of fig2: ~7 s on 2 cores
def test_a_simulation_with_a_bar_gives_the_same_bits(capsys):
    s = jg.presets.fig2()
    quiet = jg.simulate(s, 1e-4, fields=("u", "energy_error"))
    shown = jg.simulate(s, 1e-4, fields=("u", "energy_error"), progress_meter=jg.TqdmProgressMeter())
    err = capsys.readouterr().err
    assert "simulate: 100%" in err
    np.testing.assert_array_equal(np.asarray(quiet.u), np.asarray(shown.u))
    # progress_meter=None: no terminal here (pytest captures stderr), so no bar
    jg.simulate(s, 1e-4, fields=("u",), progress_meter=None)
    assert "simulate:" not in capsys.readouterr().err


def _read_all(fd) -> str:
    """Everything written so far to a pseudo-terminal's slave, read from its
    master (one read may return only part of it)."""
    import os
    import select

    chunks = []
    while select.select([fd], [], [], 0.2)[0]:
        chunks.append(os.read(fd, 65536))
    return b"".join(chunks).decode()


def test_a_bar_on_a_terminal_without_a_size_is_drawn_80_columns_wide(monkeypatch):
    """A fresh pseudo-terminal says 0 x 0 (ssh without a tty size, some CI
    runners): tqdm sized to it draws nothing. `io.terminal_bar`, which every
    jaxgran bar uses, falls back to 80 columns there."""
    import os
    import pty
    import sys

    from jaxgran.integrate.progress import is_terminal, terminal_bar

    master, slave = pty.openpty()
    stream = os.fdopen(slave, "w")
    try:
        assert os.get_terminal_size(slave).columns == 0 and is_terminal(stream)
        monkeypatch.setattr(sys, "stderr", stream)
        with terminal_bar(total=4, desc="reproduce", unit="run") as bar:
            bar.update(4)
        stream.flush()
        text = _read_all(master)
    finally:
        stream.close()
        os.close(master)
    last = text.replace("\r\n", "\n").split("\r")[-1].strip()
    assert last.startswith("reproduce: 100%|") and "4/4" in last and len(last) <= 80
