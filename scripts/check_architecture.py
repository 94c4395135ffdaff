#!/usr/bin/env python3
"""Check the import rules of vnode_dolfinx's architecture (docs/architecture.md).

Pure standard library (:mod:`ast`): run it from the repository root, or give the root
as the first argument::

    python scripts/check_architecture.py [ROOT]

Each violation is printed as ``path:line: rule: message``; the exit code is 1 if there
is any, else 0. ``make lint`` runs it, and ``tests/test_architecture.py`` runs it on
the tree and on copies with planted violations.

Rules
-----
``tier``
    Every module of ``vnode_dolfinx`` has a tier (the tables below): 0 base
    (``_compat``, ``_log``, ``_mpi``, ``_lazy``), 1 arrays (``core``, ``physics``,
    the array modules of ``collisions``), 2 bridge, 3 composition (``dynamics``,
    ``fracture``, ``shells``, ``study`` and the scene adapters of ``collisions``),
    4 the top-level ``vnode_dolfinx/__init__.py``. A module imports only from its own
    tier or lower.
``order``
    Inside tier 3 the groups are ordered: dynamics < fracture, shells, collision
    adapters < study. A module imports tier-3 modules of its own package or of a lower
    group only (so fracture and shells do not import each other or the adapters).
``third-party``
    Tier 1 never imports dolfinx, petsc4py, ufl, basix or ffcx, directly or through
    another module of the package (module-level imports only; lazy loading through
    ``vnode_dolfinx._lazy`` is not followed); ``core`` also never imports mpi4py.
``private``
    No module imports a private name (leading underscore, dunders excepted) of another
    module: neither ``from x import _y`` nor ``x._y`` on a name bound to an imported
    module of the package. A private module (``vnode_dolfinx/_compat.py``,
    ``vnode_dolfinx/shells/_parallel.py``, ...) is private to the package that holds
    it: modules inside that package may import it and its public names (so the
    top-level ``_compat``, ``_log``, ``_mpi`` and ``_lazy`` serve all of
    ``vnode_dolfinx``; ``shells/_parallel.py`` serves ``shells`` only). Users (demos/,
    benchmarks/, the Python blocks of README.md and docs/*.md, and
    ``tests/**/test_docs*.py``, which run documentation examples) import nothing
    private of the package at all; demo- or benchmark-local helper modules such as
    ``demos/_collide.py`` are theirs to import, but not their private names. Other
    tests are not checked: a test of a private module imports it by design.
    Inside the package, private names of third-party modules (``MPI._typedict``) are
    not checked.
``function-import``
    No import statement inside a function or method of ``vnode_dolfinx`` (no dodging
    cycles at call time), and no ``importlib.import_module``/``__import__`` call,
    except in the one lazy-loading helper ``vnode_dolfinx._lazy`` (optional
    third-party parts: gmsh, meshio, matplotlib, h5py, ipctk; and the lazy names of
    the package ``__init__`` files) and in ``vnode_dolfinx._compat`` (dolfinx
    submodules that exist in one version only).
``cycle``
    No cycle among the module-level imports of ``vnode_dolfinx`` (imports under
    ``if TYPE_CHECKING:`` do not run and are left out). Importing a submodule
    ``a.b.c`` counts as an edge to ``a.b.c`` only; importing a name from a package
    counts as an edge to the package's ``__init__``.

Names loaded through ``vnode_dolfinx._lazy`` (the tables of ``lazy_attributes``,
``module(...)``, ``optional(...)``) are strings, not imports: no rule follows them.
They are the sanctioned way to defer a heavy part, and the tests of
``tests/test_api.py`` check what each one loads.

Edit :data:`ADAPTERS` (the scene adapters of ``collisions``) and the tables next to
it when modules move.
"""

from __future__ import annotations

import ast
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

# ---------------------------------------------------------------------------------
# Tables: edit these when modules move.
# ---------------------------------------------------------------------------------

#: Scene adapters of ``vnode_dolfinx.collisions``: modules that read a ``Mechanics``
#: (tier 3). Every other module of ``collisions`` is an array module (tier 1), also
#: ``ipc_backend`` (it works on W, positions and faces only).
ADAPTERS: frozenset[str] = frozenset(
    {
        "vnode_dolfinx.collisions.scene_map",
        "vnode_dolfinx.collisions.self_scene",
        "vnode_dolfinx.collisions.rigid",
    }
)

#: Tier of a module by the longest matching prefix (module or package).
TIERS: dict[str, int] = {
    "vnode_dolfinx._compat": 0,
    "vnode_dolfinx._log": 0,
    "vnode_dolfinx._mpi": 0,
    "vnode_dolfinx._lazy": 0,
    "vnode_dolfinx.core": 1,
    "vnode_dolfinx.physics": 1,
    "vnode_dolfinx.collisions": 1,
    "vnode_dolfinx.bridge": 2,
    "vnode_dolfinx.dynamics": 3,
    "vnode_dolfinx.fracture": 3,
    "vnode_dolfinx.shells": 3,
    "vnode_dolfinx.study": 3,
}
#: The top-level ``vnode_dolfinx/__init__.py`` (tier 4) may import anything.
TOP = "vnode_dolfinx"
TIER_NAMES = {0: "base", 1: "arrays", 2: "bridge", 3: "composition", 4: "top level"}

#: Order of the tier-3 groups: a module imports groups of lower rank or its own
#: package. The collision adapters form the group "collisions".
ORDER: dict[str, int] = {"dynamics": 0, "fracture": 1, "shells": 1, "collisions": 1, "study": 2}

#: Third-party packages that tier 1 never imports, and the extra ones per package.
HEAVY: frozenset[str] = frozenset({"dolfinx", "petsc4py", "ufl", "basix", "ffcx"})
HEAVY_EXTRA: dict[str, frozenset[str]] = {"vnode_dolfinx.core": frozenset({"mpi4py"})}

#: Modules allowed to import at call time (``import`` in a function, importlib).
DYNAMIC_IMPORTS: frozenset[str] = frozenset({"vnode_dolfinx._lazy", "vnode_dolfinx._compat"})

#: Files checked as users of the package (rule ``private`` only), relative globs.
USER_GLOBS: tuple[str, ...] = ("demos/**/*.py", "benchmarks/**/*.py", "tests/**/test_docs*.py")
DOC_GLOBS: tuple[str, ...] = ("README.md", "docs/**/*.md")

PACKAGE = "vnode_dolfinx"


@dataclass(frozen=True, order=True)
class Violation:
    """One broken rule at ``path:line``."""

    path: str
    line: int
    rule: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.rule}: {self.message}"


@dataclass
class Module:
    """A module of the package with its module-level imports."""

    name: str
    path: Path
    is_package: bool
    #: (line, target module, type_checking_only) per module-level import edge.
    edges: list[tuple[int, str, bool]] = field(default_factory=list)
    #: (line, third-party top-level name) per module-level import.
    third: list[tuple[int, str]] = field(default_factory=list)


def tier(name: str) -> int | None:
    """Tier of the module ``name`` (see :data:`TIERS`, :data:`ADAPTERS`); None if the
    tables do not place it."""
    if name == TOP:
        return 4
    if name in ADAPTERS:
        return 3
    found = [p for p in TIERS if name == p or name.startswith(p + ".")]
    return TIERS[max(found, key=len)] if found else None


def group(name: str) -> str:
    """The tier-3 group of ``name`` (its subpackage, ``collisions`` for adapters)."""
    return name.split(".")[1]


def is_private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def package_of(mod: Module) -> str:
    return mod.name if mod.is_package else mod.name.rpartition(".")[0]


def private_module_ok(importer: str | None, target: str) -> str | None:
    """None if ``importer`` may import module ``target``; else the private part.

    A private module is private to the package holding it (see rule ``private``);
    ``importer`` None stands for a user (demo, docs), which may import no private
    module of the package.
    """
    parts = target.split(".")
    for i, part in enumerate(parts):
        if is_private(part):
            owner = ".".join(parts[:i])
            if importer is None or not (importer == owner or importer.startswith(owner + ".")):
                return ".".join(parts[: i + 1])
    return None


def discover(root: Path) -> dict[str, Module]:
    """Every module of the package below ``root``, by dotted name."""
    mods = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        name = ".".join(parts)
        mods[name] = Module(name, path, is_pkg)
    return mods


def resolve_from(node: ast.ImportFrom, current: str, is_package: bool) -> str:
    """Absolute module of ``from <module> import ...`` in module ``current``."""
    if not node.level:
        return node.module or ""
    base = current.split(".") if is_package else current.split(".")[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def type_checking_lines(tree: ast.Module) -> set[int]:
    """Ids of the import nodes under a module-level ``if TYPE_CHECKING:`` (or
    ``typing.TYPE_CHECKING``)."""
    out = set()
    for node in tree.body:
        if isinstance(node, ast.If):
            t = node.test
            if (getattr(t, "id", None) or getattr(t, "attr", "")) == "TYPE_CHECKING":
                for sub in node.body:
                    for n in ast.walk(sub):
                        if isinstance(n, (ast.Import, ast.ImportFrom)):
                            out.add(id(n))
    return out


class Scanner:
    """Collect the imports of one source (a module of the package or a user file)."""

    def __init__(self, rel: str, mods: dict[str, Module], mod: Module | None, line0: int = 0):
        self.rel = rel
        self.mods = mods
        self.mod = mod
        self.line0 = line0
        self.depth = 0
        self.tc: set[int] = set()
        self.violations: list[Violation] = []
        #: local name -> module of the package bound to it by an import
        self.bound: dict[str, str] = {}

    # -- helpers ------------------------------------------------------------------
    def add(self, node: ast.AST, rule: str, message: str) -> None:
        self.violations.append(Violation(self.rel, self.line0 + node.lineno, rule, message))

    @property
    def importer(self) -> str | None:
        return None if self.mod is None else package_of(self.mod)

    def check_private_module(self, node: ast.AST, target: str) -> None:
        if not (target == PACKAGE or target.startswith(PACKAGE + ".")):
            return
        bad = private_module_ok(self.importer, target)
        if bad is not None:
            who = "users" if self.mod is None else f"{self.mod.name}"
            self.add(node, "private", f"{who} may not import private module {bad}")

    def edge(self, node: ast.AST, target: str) -> None:
        if self.mod is not None and self.depth == 0:
            self.mod.edges.append((self.line0 + node.lineno, target, id(node) in self.tc))

    def third(self, node: ast.AST, name: str) -> None:
        if self.mod is not None and self.depth == 0 and id(node) not in self.tc:
            self.mod.third.append((self.line0 + node.lineno, name.split(".")[0]))

    def in_function(self, node: ast.AST, what: str) -> None:
        if self.mod is not None and self.depth > 0 and self.mod.name not in DYNAMIC_IMPORTS:
            self.add(
                node,
                "function-import",
                f"{what} inside a function (import at module level, or load an optional "
                "part through vnode_dolfinx._lazy)",
            )

    # -- the walk -----------------------------------------------------------------
    def run(self, tree: ast.AST) -> None:
        """One iterative walk (imports, calls), then the attribute chains (they need
        every name an import binds, wherever the import is)."""
        funcs = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)
        attributes = []
        stack = [(tree, 0)]
        while stack:
            node, depth = stack.pop()
            self.depth = depth
            if isinstance(node, ast.Import):
                self.visit_Import(node)
                continue
            if isinstance(node, ast.ImportFrom):
                self.visit_ImportFrom(node)
                continue
            if isinstance(node, ast.Attribute):
                attributes.append(node)
            elif isinstance(node, ast.Call):
                self.visit_Call(node)
            inner = depth + 1 if isinstance(node, funcs) else depth
            stack.extend((child, inner) for child in ast.iter_child_nodes(node))
        for node in attributes:
            self.visit_Attribute(node)

    def visit_Import(self, node):
        self.in_function(node, f"import {', '.join(a.name for a in node.names)}")
        for alias in node.names:
            name = alias.name
            if name == PACKAGE or name.startswith(PACKAGE + "."):
                self.check_private_module(node, name)
                self.edge(node, name)
                if alias.asname:
                    self.bound[alias.asname] = name
                else:
                    self.bound[PACKAGE] = PACKAGE
            else:
                self.third(node, name)

    def visit_ImportFrom(self, node):
        if self.mod is not None:
            base = resolve_from(node, self.mod.name, self.mod.is_package)
        else:
            base = node.module or ""
        self.in_function(node, f"from {'.' * node.level}{node.module or ''} import ...")
        if base == "__future__":
            return
        ours = base == PACKAGE or base.startswith(PACKAGE + ".")
        if not ours:
            self.third(node, base)
            for alias in node.names:
                if is_private(alias.name) and self.mod is None and not node.level:
                    self.add(node, "private", f"imports private name {alias.name} from {base}")
            return
        self.check_private_module(node, base)
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            if sub in self.mods:
                self.check_private_module(node, sub)
                self.edge(node, sub)
                self.bound[alias.asname or alias.name] = sub
            else:
                if alias.name == "*":
                    pass
                elif is_private(alias.name):
                    self.add(node, "private", f"imports private name {alias.name} from {base}")
                self.edge(node, base)

    def visit_Attribute(self, node):
        chain = []
        cur = node
        while isinstance(cur, ast.Attribute):
            chain.append(cur.attr)
            cur = cur.value
        if isinstance(cur, ast.Name) and cur.id in self.bound:
            chain.reverse()
            target = self.bound[cur.id]
            for attr in chain:
                sub = f"{target}.{attr}"
                if sub in self.mods:
                    self.check_private_module(node, sub)
                    target = sub
                    continue
                if is_private(attr):
                    self.add(node, "private", f"uses private name {attr} of module {target}")
                break

    def visit_Call(self, node):
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if name in ("import_module", "__import__") and self.mod is not None:
            if self.mod.name not in DYNAMIC_IMPORTS:
                self.add(
                    node,
                    "function-import",
                    f"{name}() outside vnode_dolfinx._lazy (load lazily through the helper)",
                )


def scan_source(
    text: str, rel: str, mods: dict[str, Module], mod: Module | None, line0: int = 0
) -> list[Violation]:
    """Scan one source text; fills ``mod.edges``/``mod.third``; returns violations.

    Results are kept per text and module set, so repeated checks of trees that differ
    in a few files (the tests) rescan only those."""
    key = (text, rel, line0, mod and (mod.name, mod.is_package), frozenset(mods))
    if key in _SCANNED:
        edges, third, violations = _SCANNED[key]
        if mod is not None:
            mod.edges[:], mod.third[:] = edges, third
        return list(violations)
    violations = _scan(text, rel, mods, mod, line0)
    if mod is not None:
        _SCANNED[key] = (list(mod.edges), list(mod.third), list(violations))
    else:
        _SCANNED[key] = ([], [], list(violations))
    return violations


_SCANNED: dict[tuple, tuple[list, list, list]] = {}


def _scan(
    text: str, rel: str, mods: dict[str, Module], mod: Module | None, line0: int
) -> list[Violation]:
    try:
        tree = ast.parse(text)
    except SyntaxError as e:
        if mod is None:  # a documentation fragment that is not a whole program
            return []
        return [Violation(rel, line0 + (e.lineno or 1), "syntax", str(e.msg))]
    sc = Scanner(rel, mods, mod, line0)
    sc.tc = type_checking_lines(tree)
    sc.run(tree)
    return sc.violations


def check_tiers(mods: dict[str, Module], rel) -> list[Violation]:
    """Rules ``tier`` and ``order``."""
    out = []
    for m in mods.values():
        tm = tier(m.name)
        if tm is None:
            out.append(
                Violation(rel(m.path), 1, "tier", f"{m.name} has no tier (add it to the tables)")
            )
            continue
        for line, target, _tc in m.edges:
            if target not in mods and target.rpartition(".")[0] in mods:
                target = target.rpartition(".")[0]
            if target not in mods:
                continue
            tt = tier(target)
            if tt is None:
                continue
            if tt > tm:
                out.append(
                    Violation(
                        rel(m.path),
                        line,
                        "tier",
                        f"{m.name} (tier {tm} {TIER_NAMES[tm]}) imports {target} "
                        f"(tier {tt} {TIER_NAMES[tt]})",
                    )
                )
            elif tm == tt == 3 and group(m.name) != group(target):
                gm, gt = group(m.name), group(target)
                if ORDER[gt] >= ORDER[gm]:
                    out.append(
                        Violation(
                            rel(m.path),
                            line,
                            "order",
                            f"{m.name} ({gm}) imports {target} ({gt}); tier 3 order is "
                            "dynamics < fracture, shells, collision adapters < study",
                        )
                    )
    return out


def check_heavy(mods: dict[str, Module], rel) -> list[Violation]:
    """Rule ``third-party``: tier 1 reaches no heavy package, directly or transitively."""
    deps: dict[str, list[tuple[int, str]]] = {}
    for m in mods.values():
        deps[m.name] = []
        for line, target, tc in m.edges:
            if tc:
                continue
            if target not in mods and target.rpartition(".")[0] in mods:
                target = target.rpartition(".")[0]
            if target in mods:
                deps[m.name].append((line, target))
    memo: dict[str, dict[str, str]] = {}

    def reach(name: str, stack: set[str]) -> dict[str, str]:
        """Heavy package -> the path of modules that imports it (module-level)."""
        if name in memo:
            return memo[name]
        found = {t: name for _, t in mods[name].third}
        stack.add(name)
        for _, dep in deps[name]:
            if dep in stack:
                continue
            for pkg, via in reach(dep, stack).items():
                found.setdefault(pkg, f"{name} -> {via}")
        stack.discard(name)
        memo[name] = found
        return found

    def banned_for(name: str) -> frozenset[str]:
        if tier(name) != 1:
            return frozenset()
        extra = [v for k, v in HEAVY_EXTRA.items() if name == k or name.startswith(k + ".")]
        return HEAVY.union(*extra)

    out = []
    for m in mods.values():
        if tier(m.name) != 1:
            continue
        banned = banned_for(m.name)
        direct = {t: line for line, t in reversed(m.third)}
        for pkg in sorted(banned & set(direct)):
            out.append(
                Violation(rel(m.path), direct[pkg], "third-party", f"{m.name} imports {pkg}")
            )
        for line, dep in deps[m.name]:
            for pkg, via in sorted(reach(dep, set()).items()):
                # reported once, where the chain leaves the modules banned from pkg
                if pkg in banned and pkg not in direct and pkg not in banned_for(dep):
                    out.append(
                        Violation(
                            rel(m.path),
                            line,
                            "third-party",
                            f"{m.name} imports {pkg} through {via}",
                        )
                    )
    return sorted(set(out))


def check_cycles(mods: dict[str, Module], rel) -> list[Violation]:
    """Rule ``cycle``: strongly connected components of the module-level imports."""
    graph: dict[str, dict[str, int]] = {}
    for m in mods.values():
        g = graph.setdefault(m.name, {})
        for line, target, tc in m.edges:
            if tc:
                continue
            if target not in mods and target.rpartition(".")[0] in mods:
                target = target.rpartition(".")[0]
            if target in mods and target != m.name:
                g.setdefault(target, line)
    # Tarjan, iterative
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    comps: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    comps.append(sorted(comp))
    out = []
    for comp in comps:
        members = set(comp)
        # one cycle through the first member, by breadth-first search inside the component
        first = comp[0]
        prev: dict[str, str] = {}
        frontier = [first]
        cycle = None
        while frontier and cycle is None:
            nxt_frontier = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w not in members:
                        continue
                    if w == first:
                        path = [v]
                        while path[-1] != first:
                            path.append(prev[path[-1]])
                        cycle = [first, *reversed(path[:-1]), first]
                        break
                    if w not in prev:
                        prev[w] = v
                        nxt_frontier.append(w)
                if cycle is not None:
                    break
            frontier = nxt_frontier
        path = cycle or [*comp, comp[0]]
        extra = f" (one of {len(comp)} modules in the cycle)" if len(comp) > len(path) - 1 else ""
        out.append(
            Violation(
                rel(mods[first].path),
                graph[first][path[1]] if path[1] in graph[first] else 1,
                "cycle",
                "import cycle " + " -> ".join(path) + extra,
            )
        )
    return out


FENCE = re.compile(r"^```(?:python|py)\s*$")


def doc_blocks(text: str) -> list[tuple[int, str]]:
    """The ```python blocks of a Markdown text: (line before the block, code)."""
    out, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        if FENCE.match(lines[i].strip()):
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            out.append((i + 1, "\n".join(lines[i + 1 : j])))
            i = j
        i += 1
    return out


def check(root: Path) -> list[Violation]:
    """Every violation of the rules under the repository ``root``."""
    root = Path(root)
    mods = discover(root)

    def rel(p: Path) -> str:
        return p.relative_to(root).as_posix()

    out: list[Violation] = []
    for m in mods.values():
        out += scan_source(m.path.read_text(encoding="utf-8"), rel(m.path), mods, m)
    for pattern in USER_GLOBS:
        for path in sorted(root.glob(pattern)):
            out += scan_source(path.read_text(encoding="utf-8"), rel(path), mods, None)
    for pattern in DOC_GLOBS:
        for path in sorted(root.glob(pattern)):
            for line0, code in doc_blocks(path.read_text(encoding="utf-8")):
                out += scan_source(code, rel(path), mods, None, line0)
    out += check_tiers(mods, rel)
    out += check_heavy(mods, rel)
    out += check_cycles(mods, rel)
    return sorted(set(out))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0]) if argv else Path(__file__).resolve().parents[1]
    violations = check(root)
    for v in violations:
        print(v)
    if violations:
        counts: dict[str, int] = {}
        for v in violations:
            counts[v.rule] = counts.get(v.rule, 0) + 1
        summary = ", ".join(f"{k} {n}" for k, n in sorted(counts.items()))
        print(f"{len(violations)} architecture violations ({summary})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
