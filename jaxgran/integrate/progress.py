"""Progress meters, in diffrax's shape: an `AbstractProgressMeter` is passed
to an entry point (`progress_meter=`), which calls `init`, then `step` as the
work goes, then `close`. Everything here runs on the host: a sweep moves its
meter once per chunk, `optimise` once per step, `reproduce` once per part;
`simulate` moves it once per save interval through a host callback compiled
into the run, which with the default meter it asks for only for runs
estimated to be long (`jaxgran.integrate.estimate.LARGE_SECONDS`), since the
callback costs a little at every save (an explicit meter that draws is moved
in any run).

- `NoProgressMeter`: nothing.
- `TqdmProgressMeter`: a tqdm bar on stderr (80 columns on a terminal that
  does not say its size, where tqdm would draw nothing).
- `TextProgressMeter`: one line on stderr per step (for logs).
- `AutoProgressMeter` (the default everywhere): a tqdm bar where stderr is a
  terminal or in a notebook, nothing elsewhere (logs, pipes, CI).

A meter never changes a number: it only reads the progress it is given.
"""

from __future__ import annotations

import abc
import contextlib
import os
import sys
from typing import ClassVar

import equinox as eqx

__all__ = ["AbstractProgressMeter", "AutoProgressMeter", "NoProgressMeter", "TextProgressMeter",
           "TqdmProgressMeter", "as_meter", "is_terminal", "terminal_bar"]


def is_terminal(stream) -> bool:
    """Whether `stream` is a terminal (a log, a pipe or a notebook's stderr is
    not); False for a stream without isatty or a closed one."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _in_notebook() -> bool:
    return "ipykernel" in sys.modules


def terminal_bar(**kwargs):
    """A tqdm bar on stderr, sized to the terminal when it says its size. A
    pseudo-terminal without one says 0 x 0, where tqdm would draw nothing at
    all, so the bar is then 80 columns wide. Every jaxgran bar is one of these."""
    from tqdm import tqdm

    try:
        size = os.get_terminal_size(sys.stderr.fileno())
        sized = size.columns > 0 and size.lines > 0
    except (AttributeError, ValueError, OSError):
        sized = False
    size_kw = {"dynamic_ncols": True} if sized else {"ncols": 80, "nrows": 24}
    return tqdm(file=sys.stderr, **size_kw, **kwargs)


class AbstractProgressMeter(eqx.Module):
    """A progress meter: `init(total, desc, unit) -> state`, `step(state, done,
    note)` with the work done so far (in `unit`s), `write(state, line)` for a
    line of text above the meter, `close(state)`. `shows` says whether it
    draws anything (so that the work it meters can skip preparing ticks).

    Example:
        ```python
        class Recorder(jg.AbstractProgressMeter):   # keeps the progress it is given

            def init(self, total, desc, unit="it", done=0.0):
                return {"desc": desc, "unit": unit, "total": total, "seen": []}

            def step(self, state, done, note=None):
                state["seen"].append(done)

            def close(self, state):
                print(f"{state['desc']}: {len(state['seen'])} updates, the last at "
                      f"{state['seen'][-1] * 1e6:.0f} of {state['total'] * 1e6:.0f} u{state['unit']}")

        # an explicit meter meters any run: simulate moves it at every save, in simulated time (s)
        sol = jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-5, progress_meter=Recorder())
        ```
    """

    shows: ClassVar[bool] = True

    def resolve(self) -> AbstractProgressMeter:
        """The meter to use now (`AutoProgressMeter` decides here)."""
        return self

    @abc.abstractmethod
    def init(self, total: float, desc: str, unit: str = "it", done: float = 0.0):
        """Start metering `total` units of work, `done` of them already done."""

    @abc.abstractmethod
    def step(self, state, done: float, note: str | None = None) -> None:
        """The work done so far is `done` units (`note`: a short status)."""

    def write(self, state, line: str) -> None:
        """A line of text (printed on stdout, above a bar)."""
        print(line, flush=True)

    @abc.abstractmethod
    def close(self, state) -> None:
        """Finish (the bar stays on screen)."""


class NoProgressMeter(AbstractProgressMeter):
    """Shows nothing.

    Example:
        ```python
        # no bar, even on a terminal and for a long run (any entry point takes one:
        # sweep, sensitivity, optimise, fit, ...)
        sol = jg.simulate(jg.presets.fig2(), 3e-4, progress_meter=jg.NoProgressMeter())
        assert not jg.NoProgressMeter.shows
        print(f"{float(sol.energy_fraction('near')[-1]):.3f} of E_in reflected at 300 us")
        ```
    """

    shows: ClassVar[bool] = False

    def init(self, total, desc, unit="it", done=0.0):
        return None

    def step(self, state, done, note=None):
        pass

    def close(self, state):
        pass


class TqdmProgressMeter(AbstractProgressMeter):
    """A tqdm bar on stderr (`terminal_bar`; in a notebook, tqdm's widget).

    Example:
        ```python
        # a bar in simulated time (s) for any run (the default, AutoProgressMeter,
        # draws one only for runs estimated to be long)
        sol = jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-5, progress_meter=jg.TqdmProgressMeter())
        print(f"{float(sol.energy_fraction('transmitted')[-1]):.3f} of E_in transmitted at 300 us")
        ```
    """

    def init(self, total, desc, unit="it", done=0.0):
        if _in_notebook() and not is_terminal(sys.stderr):
            from tqdm.auto import tqdm

            return tqdm(total=total, initial=done, desc=desc, unit=unit, file=sys.stderr, leave=True)
        style = {}
        if unit == "s":  # simulated time: 3 significant digits, in s
            style = {"unit_scale": True, "bar_format": "{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s "
                                                        "[{elapsed}<{remaining}]"}
        return terminal_bar(total=total, initial=done, desc=desc, unit=unit, leave=True, **style)

    def step(self, state, done, note=None):
        if note is not None:
            state.set_postfix_str(note, refresh=False)
        if done != state.n:
            state.update(done - state.n)
        else:
            state.refresh()

    def write(self, state, line):
        state.write(line, file=sys.stdout)

    def close(self, state):
        state.close()


class TextProgressMeter(AbstractProgressMeter):
    """One line per step on stderr ('DESC: DONE/TOTAL UNIT, NOTE'), for logs.

    Example:
        ```python
        # simulate steps it at each save (here every 100 us) and once at the end:
        # lines such as "simulate: 0.0001/0.0003 s" on stderr
        sol = jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-4, progress_meter=jg.TextProgressMeter())
        print(f"{float(sol.energy_fraction('transmitted')[-1]):.3f} of E_in transmitted at 300 us")
        ```
    """

    def init(self, total, desc, unit="it", done=0.0):
        return {"total": total, "desc": desc, "unit": unit}

    def step(self, state, done, note=None):
        extra = f", {note}" if note else ""
        print(f"{state['desc']}: {done:g}/{state['total']:g} {state['unit']}{extra}", file=sys.stderr, flush=True)

    def close(self, state):
        pass


class AutoProgressMeter(AbstractProgressMeter):
    """The default: a `TqdmProgressMeter` where stderr is a terminal or in a
    notebook, else a `NoProgressMeter` (logs, pipes, CI).

    Example:
        ```python
        meter = jg.AutoProgressMeter().resolve()   # decides now, from where stderr goes
        assert isinstance(meter, (jg.TqdmProgressMeter, jg.NoProgressMeter))
        # the default of every entry point: simulate draws it only for runs estimated to be long
        sol = jg.simulate(jg.presets.fig2(), 3e-4, progress_meter=jg.AutoProgressMeter())
        print(type(meter).__name__, f"{float(sol.energy_fraction('near')[-1]):.3f} of E_in reflected")
        ```
    """

    def resolve(self) -> AbstractProgressMeter:
        if is_terminal(sys.stderr) or _in_notebook():
            return TqdmProgressMeter()
        return NoProgressMeter()

    def init(self, total, desc, unit="it", done=0.0):
        raise TypeError("AutoProgressMeter decides at the start of the work: call resolve() first")

    def step(self, state, done, note=None):
        raise TypeError("AutoProgressMeter decides at the start of the work: call resolve() first")

    def close(self, state):
        raise TypeError("AutoProgressMeter decides at the start of the work: call resolve() first")


def as_meter(meter) -> AbstractProgressMeter:
    """A resolved meter from `meter` (None: the default, `AutoProgressMeter`)."""
    if meter is None:
        meter = AutoProgressMeter()
    if not isinstance(meter, AbstractProgressMeter):
        raise ValueError(f"progress_meter must be a jaxgran progress meter (NoProgressMeter(), "
                         f"TqdmProgressMeter(), TextProgressMeter(), AutoProgressMeter()), got {meter!r}")
    return meter.resolve()


@contextlib.contextmanager
def metering(meter: AbstractProgressMeter, total: float, desc: str, unit: str = "it", done: float = 0.0):
    """`meter.init(...)` ... `meter.close(state)` around a block; yields a
    `Progress` to move the meter."""
    state = meter.init(total, desc, unit, done)
    try:
        yield Progress(meter, state)
    finally:
        meter.close(state)


class Progress:
    """A meter and its state, in use (`metering`)."""

    def __init__(self, meter, state):
        self.meter, self.state = meter, state

    def step(self, done: float, note: str | None = None) -> None:
        self.meter.step(self.state, done, note)

    def write(self, line: str) -> None:
        self.meter.write(self.state, line)


#: The meter a `simulate` run's host callback moves (one run at a time).
_TICKING: list = [None]


def tick(t) -> None:
    """The host callback of a metered `simulate` run: the simulated time t, s."""
    progress = _TICKING[0]
    if progress is not None:
        progress.step(float(t))


@contextlib.contextmanager
def ticking(progress: Progress):
    """Route `tick` to `progress` within the block."""
    _TICKING[0] = progress
    try:
        yield
    finally:
        _TICKING[0] = None
