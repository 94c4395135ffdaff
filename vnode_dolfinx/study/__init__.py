"""Studies and reports behind the ``vnode-study`` command line.

Each subcommand lives in its own module ``vnode_dolfinx/study/cmd_<name>.py`` and is
found automatically (see :mod:`vnode_dolfinx.study.cli`).

The cracked-plate study is also a Python API (loaded on first use, so the command
line starts without dolfinx): :class:`SifCase`, :func:`run_sif` (K per tip),
:func:`run_ladder` (error against run time) and the crack-tip enrichment
:class:`TipEnrichment` (``SifCase(..., enrich="tip")``).
"""

from __future__ import annotations

from vnode_dolfinx._lazy import lazy_attributes

__all__ = ["SifCase", "TipEnrichment", "run_ladder", "run_sif"]

__getattr__, __dir__ = lazy_attributes(
    __name__,
    {
        "SifCase": f"{__name__}.plates",
        "run_sif": f"{__name__}.plates",
        "run_ladder": f"{__name__}.convergence",
        "TipEnrichment": f"{__name__}.enrich",
    },
)
