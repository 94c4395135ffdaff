"""Studies and reports behind the ``vnode-study`` command line.

Each subcommand lives in its own module ``vnode_dolfinx/study/cmd_<name>.py`` and is
found automatically (see :mod:`vnode_dolfinx.study.cli`).
"""

from __future__ import annotations

__all__: list[str] = []
