"""The reference documentation (docs/api/, built by `mkdocs build --strict` in
.ci/run): every public name is on a page, has an example, and the examples run.

The public names are those of `jaxgran.__all__`, of each sub-package's
`__all__` and of the presets and materials libraries. An example is the first
```python block of an `Example:` section of the docstring; it runs in a fresh
namespace holding `jg`, `np`, `jnp` and `jax` (docs/api/index.md)."""

import importlib
import inspect
import re
import textwrap
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg

DOCS = Path(__file__).resolve().parent.parent / "docs"
NAMESPACES = ["jaxgran"] + [f"jaxgran.{s}" for s in (
    "model", "model.contact", "model.drives", "model.presets", "model.materials", "observe", "integrate", "io",
    "workflows", "plots", "paper")]
FENCE = re.compile(r"^Examples?:\s*\n(?:.*\n)*?\s*```python\n(.*?)\n\s*```", re.M | re.S)


def public_names():
    """[(path, object)]: each public object once, under the first path that names it."""
    seen = {}
    for ns in NAMESPACES:
        module = importlib.import_module(ns)
        for name in module.__all__:
            obj = getattr(module, name)
            if not isinstance(obj, types.ModuleType):
                seen.setdefault(id(obj), (f"{ns}.{name}", obj))
    return list(seen.values())


def documentable(obj) -> bool:
    return inspect.isclass(obj) or inspect.isfunction(obj) or callable(obj)


def example(obj):
    m = FENCE.search((inspect.getdoc(obj) or "") + "\n")
    return None if m is None else textwrap.dedent(m.group(1))


def documented_objects():
    """ids of the objects the API pages render: each `::: path` target, and
    the members of a module target (as `show_root_heading: false` pages do)."""
    ids = set()
    for page in (DOCS / "api").glob("*.md"):
        for path in re.findall(r"^::: ([\w.]+)", page.read_text(), re.M):
            module_name, _, attr = path.rpartition(".")
            try:
                obj = importlib.import_module(path)
            except ModuleNotFoundError:
                obj = getattr(importlib.import_module(module_name), attr)
            ids.add(id(obj))
            if isinstance(obj, types.ModuleType):
                ids.update(id(getattr(obj, n)) for n in getattr(obj, "__all__", ()))
    return ids


def test_every_public_name_is_on_an_api_page():
    on_pages = documented_objects()
    text = "\n".join(page.read_text() for page in (DOCS / "api").glob("*.md"))
    # each is rendered by `::: path`; a string such as __version__ may instead be named in a page's text
    missing = [path for path, obj in public_names()
               if id(obj) not in on_pages and not (isinstance(obj, str) and path in text)]
    assert not missing, f"public names on no page of docs/api/: {missing}"


def test_every_public_function_and_class_has_a_docstring_and_an_example():
    names = [(p, o) for p, o in public_names() if documentable(o)]
    assert len(names) > 100
    no_doc = [p for p, o in names if not (inspect.getdoc(o) or "").strip()]
    no_example = [p for p, o in names if example(o) is None]
    assert not no_doc and not no_example, f"without a docstring: {no_doc}; without an example: {no_example}"


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p, o in public_names() if documentable(o)])
def test_the_example_runs(path, tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    obj = dict(public_names())[path]
    monkeypatch.chdir(tmp_path)
    code = example(obj)
    exec(compile(code, f"<example of {path}>", "exec"), {"jg": jg, "np": np, "jnp": jnp, "jax": jax})
