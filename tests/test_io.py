"""Files jaxgran writes: atomic, with the mode a plain open() would give."""

import os

from jaxgran.io import write_text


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
