"""Files jaxgran writes: atomic, with the mode a plain open() would give."""

import os

from jaxgran.io.files import write_text


def test_written_files_respect_the_umask_and_keep_their_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.txt", "x")
        assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o644
        os.chmod(tmp_path / "a.txt", 0o640)
        write_text(tmp_path / "a.txt", "y")
        assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o640
    finally:
        os.umask(old)


def test_temporaries_are_named_and_stale_ones_removed(tmp_path):
    """A temporary left by a process killed during a save is named after its
    target and its process, and the next write of that target removes it;
    one of a live process is left alone."""
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".report.md.jaxgran-tmp-{dead}-abc123.md"
    live = tmp_path / f".report.md.jaxgran-tmp-{os.getppid()}-def456.md"
    other = tmp_path / f".other.md.jaxgran-tmp-{dead}-ghi789.md"
    for f in (stale, live, other):
        f.write_text("partial")
    write_text(tmp_path / "report.md", "done")
    assert (tmp_path / "report.md").read_text() == "done"
    assert not stale.exists() and live.exists() and other.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report.md.jaxgran-tmp-") and p != live]
