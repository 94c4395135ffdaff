"""A :class:`~vnode_dolfinx.dynamics.Scene` of a thin shell: the user's path.

``Scene`` itself knows nothing of shells: it takes any built mechanical system
(``Scene(body, integrator=..., system=ShellMechanics(...))``). :func:`shell_scene`
builds the :class:`~vnode_dolfinx.shells.ShellMechanics` with a preconditioner that
suits the integrator and hands it to the scene.
"""

from __future__ import annotations

from collections.abc import Sequence

from vnode_dolfinx.dynamics.integrators import Integrator, PaperNewmark
from vnode_dolfinx.dynamics.scene import Scene

from .mechanics import ShellMechanics, ShellModel

__all__ = ["default_shell_pc", "shell_scene"]


def default_shell_pc(integrator: Integrator | None) -> str:
    """The preconditioner :func:`shell_scene` picks when none is given: ``"jacobi"``
    (CG + Jacobi) for the paper's explicit scheme, whose implicit damping solves are
    mass dominated, and ``"lu"`` (MUMPS) for the implicit integrators' Newton solves,
    where bending makes CG + GAMG slow."""
    return "jacobi" if integrator is None or isinstance(integrator, PaperNewmark) else "lu"


def shell_scene(
    body,
    material,
    shell: ShellModel,
    integrator: Integrator | None = None,
    *,
    pc: str | None = None,
    mass_rule: str = "paper",
    floor: float = 1e-3,
    damping=None,
    loads: Sequence = (),
    grips: Sequence = (),
    **scene_options,
) -> Scene:
    """A scene running ``body`` (triangles in 3D) as a thin shell (collective).

    Args:
        body: the cut body.
        material: the shell's material (see :class:`ShellMechanics`).
        shell: the :class:`ShellModel`.
        integrator: as for :class:`~vnode_dolfinx.dynamics.Scene` (default
            :class:`~vnode_dolfinx.dynamics.PaperNewmark`).
        pc: preconditioner of the implicit solves; None: :func:`default_shell_pc`. A
            given value (``"gamg"`` too) is used as it is.
        mass_rule, floor, damping, loads, grips: passed to :class:`ShellMechanics`.
        **scene_options: the other options of :class:`~vnode_dolfinx.dynamics.Scene`
            (``dt``, ``cuts``, ``fracture``, ``obstacles``, ``outputs``, ...).

    Returns:
        The :class:`~vnode_dolfinx.dynamics.Scene`; its ``system`` is the
        :class:`ShellMechanics`.
    """
    system = ShellMechanics(
        body,
        material,
        shell,
        mass_rule=mass_rule,
        floor=floor,
        damping=damping,
        loads=loads,
        grips=grips,
        pc=default_shell_pc(integrator) if pc is None else pc,
    )
    return Scene(body, integrator=integrator, system=system, **scene_options)
