"""Run a notebook's code cells top to bottom in one namespace (no Jupyter needed).

Like Jupyter, a cell whose last statement is an expression has that value as
its output: it is kept in the namespace's `Out` ({code cell index: value}), so
a test can check that a cell shows a figure. `display` is a no-op stand-in for
IPython's. The environment variables in `env` hold while the notebook runs.
"""

import ast
import json
import os

import matplotlib

matplotlib.use("Agg")  # should a notebook ever use pyplot, no window opens during the tests


def _display(*objs, **kwargs):
    """IPython's `display`, as a no-op."""


def run_notebook(path, cwd, env=None):
    with open(path, encoding="utf-8") as f:
        nb = json.load(f)
    namespace = {"__name__": "__main__", "display": _display, "Out": {}}
    old_env = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    old = os.getcwd()
    os.chdir(cwd)
    try:
        for i, cell in enumerate(nb["cells"]):
            if cell["cell_type"] != "code":
                continue
            name = f"{path}[cell {i}]"
            tree = ast.parse("".join(cell["source"]), name)
            last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
            exec(compile(tree, name, "exec"), namespace)
            if last is not None:
                value = eval(compile(ast.Expression(last.value), name, "eval"), namespace)
                if value is not None:
                    namespace["Out"][i] = value
    finally:
        os.chdir(old)
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return namespace
