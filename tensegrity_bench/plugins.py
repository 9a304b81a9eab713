"""Plugins: modules of your own package that register tasks, perturbations, suites or motor codecs.

Declare the module in the entry-point group ``tensegrity_bench.plugins`` of your package::

    [project.entry-points."tensegrity_bench.plugins"]
    my_tasks = "my_package.tbench_plugin"

and the first lookup in any tbench registry (tasks, perturbations, suites, codecs; see
:mod:`tensegrity_bench.registry`) imports it, once per process, so its ``register_*`` calls run in
every process that uses the suite: a ``tbench`` command, its eval workers, a Ray sweep's workers.
``import tensegrity_bench`` alone imports no plugin.
``TBENCH_PLUGINS`` (comma-separated module names or ``.py`` files) adds modules without packaging
them, e.g. ``TBENCH_PLUGINS=my_tasks.py tbench train --task my-task``; local worker processes
inherit it (a remote Ray cluster's workers need the installed entry point). A plugin that fails
to import is named in one logged warning and skipped; the rest of tbench works without it.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

GROUP = "tensegrity_bench.plugins"
ENV_VAR = "TBENCH_PLUGINS"
LOG = logging.getLogger("tensegrity_bench.plugins")
LOADED: dict[str, str] = {}  # plugin name -> module, in load order
FAILED: dict[str, str] = {}  # plugin name -> why


def load_plugins() -> dict[str, str]:
    """Import every plugin module not imported yet (entry points first, then ``TBENCH_PLUGINS``)."""
    # An entry point may name an attribute (module:attr): the module is what counts.
    found = [(ep.name, ep.module) for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name)]
    found += [(m, m) for m in (s.strip() for s in os.environ.get(ENV_VAR, "").split(",")) if m]
    for name, module in found:
        if name in LOADED or name in FAILED:
            continue
        try:
            _import(module)
        except Exception as err:  # a broken plugin must not take the suite down with it
            FAILED[name] = f"{type(err).__name__}: {err}"
            LOG.warning("tensegrity_bench plugin %r (%s) failed to import: %s", name, module, FAILED[name])
        else:
            LOADED[name] = module
    return dict(LOADED)


def _import(target: str) -> None:
    """Import a module by name, or a ``.py`` file as the module ``tbench_plugin_<stem>``."""
    if not target.endswith(".py"):
        importlib.import_module(target)
        return
    path = Path(target).expanduser().resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no such file {target}")
    name = f"tbench_plugin_{path.stem}"
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
