"""Run a notebook's code cells top to bottom in one namespace (no Jupyter needed)."""

import json
import os

import matplotlib

matplotlib.use("Agg")


def run_notebook(path, cwd, env=None):
    os.environ.update(env or {})
    with open(path, encoding="utf-8") as f:
        nb = json.load(f)
    namespace = {"__name__": "__main__"}
    old = os.getcwd()
    os.chdir(cwd)
    try:
        for i, cell in enumerate(nb["cells"]):
            if cell["cell_type"] == "code":
                src = "".join(cell["source"])
                exec(compile(src, f"{path}[cell {i}]", "exec"), namespace)
    finally:
        os.chdir(old)
    return namespace
