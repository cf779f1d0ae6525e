"""Ctrl-C on the command line: SIGINT ends a command at once and the same way
whatever it is doing (importing, compiling, running inside XLA, inside a host
callback that JAX runs, writing a file): one line on stderr, exit status 130.

Why not Python's KeyboardInterrupt: Python runs its signal handler in the main
thread between bytecodes, so not while XLA compiles or runs a program; raised
inside a host callback (fit and optimise record their iterations by
`jax.debug.callback`) JAX catches it and the run goes on, or the runtime is torn
down mid-call (a segmentation fault). Three identical Ctrl-C's ended three ways.

Here the signal is blocked in every thread (the mask is set before JAX starts
its threads, which inherit it) and taken by one watcher thread waiting in
`signal.sigwait`, which needs nothing of the main thread. On a signal it takes
`jaxgran.io.files.RENAME_LOCK` (a rename in progress finishes first), removes
this process's unfinished temporaries, prints the line and calls `os._exit(130)`,
which runs no interpreter teardown under XLA's busy threads. So a file the
command finished writing stays, a file it was writing is not there, and nothing
else is touched: a sweep's finished chunks stay in its checkpoint, and the line
says how to resume from them (`noting`).

Only the program installs this (`jaxgran.cli.app.main` run as `jaxgran ...`); a
`main([...])` called from Python, as in the tests and notebooks, keeps the
caller's handling of SIGINT.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable

#: Exit status of an interrupted command: 128 + SIGINT, as a shell reports it.
EXIT_INTERRUPTED = 128 + signal.SIGINT

_notes: list[Callable[[], str]] = []
_ending = threading.Lock()


@contextlib.contextmanager
def noting(describe: Callable[[], str]):
    """Within the block, add `describe()` to the line an interrupt prints
    (called then, so it says what is on disk at that moment: a sweep's
    finished chunks). A note that fails is left out."""
    _notes.append(describe)
    try:
        yield
    finally:
        _notes.remove(describe)


def line() -> str:
    """The one line an interrupted command prints: "jaxgran: interrupted" and its notes."""
    parts = []
    for describe in _notes:
        with contextlib.suppress(Exception):
            text = describe()
            if text:
                parts.append(text)
    return "; ".join(["jaxgran: interrupted", *parts])


def end() -> None:
    """End the process as an interrupt does: after any rename in progress,
    with this process's unfinished temporaries removed, one line on stderr,
    status 130. Safe from any thread and from a signal handler."""
    if not _ending.acquire(blocking=False):
        return  # another thread is already ending the process
    from ..io import files

    files.RENAME_LOCK.acquire()  # never released: nothing is renamed after this
    for tmp in files.pending_temporaries():
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    with contextlib.suppress(Exception):
        # on its own line, after a progress bar that was mid-line
        sys.stderr.write("\n" + line() + "\n")
        sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def _watch(signals) -> None:
    while True:
        if signal.sigwait(signals) == signal.SIGINT:
            end()


def _handler(signum, frame) -> None:
    # in the main thread, between two bytecodes, perhaps inside a rename that holds RENAME_LOCK:
    # end from another thread, which waits for the rename while this one finishes it
    threading.Thread(target=end, name="jaxgran-sigint-end", daemon=True).start()


def install() -> None:
    """Take SIGINT for this process: block it in the calling (main) thread and
    every thread started after, and end the process from a watcher thread when
    it comes (`end`). Call before JAX is imported. Where signal masks are not
    available (Windows), a plain handler does the same, in the main thread."""
    signal.signal(signal.SIGINT, _handler)  # a thread started before install still ends the process
    if not hasattr(signal, "pthread_sigmask"):
        return
    signals = {signal.SIGINT}
    signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    threading.Thread(target=_watch, args=(signals,), name="jaxgran-sigint", daemon=True).start()
