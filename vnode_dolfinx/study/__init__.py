"""Studies and reports behind the ``vnode-study`` command line.

Each subcommand lives in its own module ``vnode_dolfinx/study/cmd_<name>.py`` and is
found automatically (see :mod:`vnode_dolfinx.study.cli`).

The cracked-plate study is also a Python API (imported on first use, so the command
line starts without dolfinx): :class:`SifCase`, :func:`run_sif` (K per tip),
:func:`run_ladder` (error against run time) and the crack-tip enrichment
:class:`TipEnrichment` (``SifCase(..., enrich="tip")``).
"""

from __future__ import annotations

import importlib

__all__ = ["SifCase", "TipEnrichment", "run_ladder", "run_sif"]

_LAZY = {
    "SifCase": "plates",
    "run_sif": "plates",
    "run_ladder": "convergence",
    "TipEnrichment": "enrich",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
