"""How a chain moves in time: the splittings, the step choice, the accuracy
pilot, the solve and its `Solution`."""

from . import accuracy, adjoint, batch, devices, estimate, options, prepare, progress, simulate, solution, solve, solvers, stepping
