"""The package's layout: no import cycles, no private names across modules, dependencies as declared."""

import ast
import sys
import tomllib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxbody"
ROOT = PACKAGE.parent


def modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        rel = p.relative_to(ROOT).with_suffix("")
        out[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = p
    return out


def imports(name: str, path: Path):
    """(module imported, names taken from it) for every import statement of a module, at any depth."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")[: len(name.split(".")) - node.level + (path.name == "__init__.py")]
                base = ".".join(parts + ([base] if base else []))
            yield base, tuple(a.name for a in node.names)


def graph() -> dict[str, set[str]]:
    mods = modules()
    g = {}
    for name, path in mods.items():
        deps = set()
        for base, names in imports(name, path):
            deps.update(m for m in [base, *(f"{base}.{n}" for n in names)] if m in mods)
        # A package's __init__ re-exporting its own children is not a cycle with them.
        g[name] = {d for d in deps - {name} if not (mods[d].name == "__init__.py" and name.startswith(d + "."))}
    return g


def test_no_import_cycles():
    g = graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for dep in g[node]:
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in g:
        if node not in state:
            visit(node, [node])
    # Cycles made only of package __init__ files re-exporting are harmless; none other may exist.
    real = [c for c in cycles if not all(modules()[m].name == "__init__.py" for m in c)]
    assert real == [], f"import cycles: {real}"


def test_no_private_names_across_modules():
    offenders = []
    for name, path in modules().items():
        for base, names in imports(name, path):
            if base.startswith("jaxbody") and base != name:
                offenders += [f"{name} imports {base}.{n}" for n in names if n.startswith("_")]
    assert offenders == []


def test_every_module_is_documented_and_short():
    for name, path in modules().items():
        tree = ast.parse(path.read_text())
        assert ast.get_docstring(tree), f"{name} has no docstring saying its place"
        assert len(path.read_text().splitlines()) <= 320, f"{name} is over 300 lines: split it by concept"


def test_runtime_dependencies_are_what_the_package_imports():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    dist = {"sklearn": "scikit-learn", "PIL": "pillow", "warp": "warp-lang"}

    def req_name(r):
        for sep in "<>=!~[; ":
            r = r.split(sep)[0]
        return r.lower()

    declared = {req_name(r) for r in project["dependencies"]}
    extras = {req_name(r) for reqs in project["optional-dependencies"].values() for r in reqs}
    used = set()
    for name, path in modules().items():
        for base, _ in imports(name, path):
            top = base.split(".")[0]
            if top and top != "jaxbody" and top not in sys.stdlib_module_names:
                used.add(dist.get(top, top).lower())
    assert used - declared - extras == set(), "imported but not declared"
    assert declared - used == set(), "declared but never imported"
    assert "scikit-learn" not in declared and "jaxopt" not in declared


#: The pipeline's order (docs/design.md): a module imports its own sub-package or one of lower rank, never one of
#: higher rank, and training and online never import each other; function-level imports count too.
RANK = {"errors": 0, "precision": 0, "memory": 0, "lazy": 0, "configs": 0, "data": 1, "persistent_jit": 1,
        "measurements": 2,
        "deformation": 3, "model": 4, "training": 5, "online": 5, "inverse": 6, "evaluation": 7, "app": 7,
        "batch": 8, "batch_command": 8, "compilation_cache": 8, "cli": 9, "cli_help": 9}
#: The one sanctioned way up: the model's convenience method ``BodyModel.reshape`` calls the public API through
#: the package's top level (``import jaxbody``), so the model layer names nothing of the online stage.
FACADE = {("jaxbody.model.body_model", "jaxbody")}


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "jaxbody" else None


def test_imports_only_go_down_the_pipeline():
    breaches = []
    for name, path in modules().items():
        here = _stage(name)
        if here is None or here == "__init__" or name == "jaxbody":
            continue
        assert here in RANK, f"{name}: a sub-package or module with no rank in RANK (say where it sits)"
        for base, names in imports(name, path):
            targets = [base] + ([f"{base}.{n}" for n in names] if base == "jaxbody" else [])
            for t in targets:
                if t == "jaxbody":
                    if (name, t) not in FACADE:
                        breaches.append(f"{name} imports the top-level package (the public API, above every stage)")
                    continue
                there = _stage(t)
                if there is None or there == here or there not in RANK:
                    continue
                if RANK[there] > RANK[here] or {here, there} == {"training", "online"}:
                    breaches.append(f"{name} imports {t}")
    assert breaches == [], breaches


def test_the_rank_table_is_the_design_documents():
    """docs/design.md states the same order."""
    text = (ROOT / "docs" / "design.md").read_text()
    assert "data < measurements < deformation < model < {training, online} < inverse < {evaluation, app} < batch, cli" \
        in text
