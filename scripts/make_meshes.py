"""Generate the meshes shipped in ``meshes/`` (run with any Python that has gmsh).

    .venv/bin/python scripts/make_meshes.py

``meshes/box.msh``: the box ``[0, 2] x [0, 0.5] x [0, 0.5]`` m, tetrahedra of size
about 0.125 m, gmsh MSH 4.1 ASCII, physical volume 1 ("solid") and boundary surfaces
1..6. The output is deterministic (one meshing thread).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gmsh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vnode_dolfinx.bridge.meshes import gmsh_box  # noqa: E402  (after the path tweak)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "meshes")
    parser.add_argument("--h", type=float, default=0.125, help="mesh size [m]")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh_box(gmsh, (2.0, 0.5, 0.5), h=args.h, name="box")
        path = args.out / "box.msh"
        gmsh.write(str(path))
        _, elem_tags, _ = gmsh.model.mesh.getElements(3)
        print(f"wrote {path}: {sum(len(t) for t in elem_tags)} tetrahedra")
    finally:
        gmsh.finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main())
