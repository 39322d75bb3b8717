"""Pages generated from the code when the site is built: one home for each fact.

* ``_generated/parameters.md``: every scenario parameter (``Scenario.describe()``) with its default
  (``Scenario.paper_default()``), unit, meaning and source: the table ``python -m uav_secure_env scenario --describe``
  prints.
* ``_generated/policies.md``: the baseline policies of the registry (``uav_secure_env.baselines``) that ``evaluate.py``,
  the reports, the leaderboard and ``EnvConfig.residual_to`` read.
* ``_generated/api.md``: the API reference, one autodoc section per module.
* ``_generated/env_spec.md``: the environment's specification, its class docstring.
* ``_generated/equations.md``: each equation label of the paper (``docs/equations.csv``, written from the paper's
  LaTeX source by ``scripts/equation_map.py``) with its printed number, its section and the functions, classes and
  modules whose docstrings or comments cite it (:func:`citations`).

The pages are written on ``builder-inited``, before Sphinx reads the sources, into ``docs/_generated/`` (not
committed). ``tests/test_docs.py`` builds the site with warnings as errors and checks these tables against the code.
"""

from __future__ import annotations

import ast
import csv
import json
import re
from collections import defaultdict
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
#: the packages whose sources are searched for citations of the paper's equations
CITING_PACKAGES = ("uav_secure_env", "solvers", "agents")
#: labels that are also ordinary words or single letters: only a parenthesised citation counts, ``(A)``, ``(IT)``,
#: ``(p01d, IT)``
_AMBIGUOUS_LENGTH = 3
_AMBIGUOUS = {"lambda", "yy"}


def equation_table(path: Path = DOCS / "equations.csv") -> list[dict[str, str]]:
    """The rows of ``docs/equations.csv``: label, equation (as printed, ``(16q)``), section (``III``), tex_line."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _pattern(label: str) -> re.Pattern:
    if len(label) <= _AMBIGUOUS_LENGTH or label in _AMBIGUOUS:
        # inside a parenthesised list of citations: "(A)", "(p01d, IT)", "(IT,"
        return re.compile(rf"\((?:[\w.]+,\s*)*{re.escape(label)}(?:,\s*[\w.]+)*\)")
    return re.compile(rf"(?<![\w.]){re.escape(label)}(?![\w])")


def _scopes(tree: ast.Module, module: str) -> list[tuple[int, int, str]]:
    """``(first line, last line, qualified name)`` of every function and class, innermost last."""
    out: list[tuple[int, int, str]] = []

    def visit(node, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}.{child.name}"
                out.append((child.lineno, child.end_lineno or child.lineno, name))
                visit(child, name)

    visit(tree, module)
    return out


def _public(name: str) -> str:
    """``name`` up to its first private part (``a.b._c.d`` -> ``a.b``; ``A.__init__`` -> ``A``): the API pages
    document public names only."""
    parts = name.split(".")
    first_private = next((i for i, part in enumerate(parts) if part.startswith("_")), len(parts))
    return ".".join(parts[:first_private])


def citations(root: Path = ROOT, labels: list[str] | None = None) -> dict[str, list[str]]:
    """For each label, the sorted qualified names (``uav_secure_env.physics.rate_gd_to_u_lower_bound``, or the module
    for a citation outside any function) whose source lines cite it."""
    labels = labels if labels is not None else [row["label"] for row in equation_table()]
    patterns = {label: _pattern(label) for label in labels}
    found: dict[str, set[str]] = defaultdict(set)
    for package in CITING_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            module = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
            text = path.read_text(encoding="utf-8")
            scopes = _scopes(ast.parse(text), module)
            for number, line in enumerate(text.splitlines(), start=1):
                for label, pattern in patterns.items():
                    if pattern.search(line):
                        inner = [name for first, last, name in scopes if first <= number <= last]
                        found[label].add(_public(inner[-1] if inner else module))
    return {label: sorted(found.get(label, ())) for label in labels}


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def parameters_page() -> str:
    from uav_secure_env import Scenario

    defaults = json.loads(json.dumps(Scenario.paper_default().to_dict()))
    rows = ["| key | default | unit | meaning | source |", "|---|---|---|---|---|"]
    for entry in Scenario.describe():
        value = defaults
        for part in entry["key"].split("."):
            value = value.get(part, "") if isinstance(value, dict) else ""
        rows.append(f"| `{entry['key']}` | {_cell(json.dumps(value))} | {_cell(entry['unit'])} | {_cell(entry['doc'])} "
                    f"| {_cell(entry['source'])} |")
    return "\n".join(rows) + "\n"


def policies_page() -> str:
    from uav_secure_env import baselines

    rows = ["| policy | what it is | needs the solver | can be a residual base |", "|---|---|---|---|"]
    for name in baselines.names():
        b = baselines.get(name)
        rows.append(f"| `{name}` | {_cell(b.description)} | {'yes' if b.solver else 'no'} | "
                    f"{'yes' if b.residual_base else 'no'} |")
    return "\n".join(rows) + "\n"


def equations_page() -> str:
    table = equation_table()
    cited = citations(labels=[row["label"] for row in table])
    rows = ["| label | equation | section | implemented or cited in |", "|---|---|---|---|"]
    for row in table:
        where = ", ".join(f"{{py:obj}}`~{name}`" for name in cited[row["label"]]) or "not cited in the code"
        rows.append(f"| `{row['label']}` | {row['equation']} | {row['section']} | {where} |")
    return "\n".join(rows) + "\n"


_ROLE = re.compile(r":(mod|func|class|meth|attr|data|obj):`")


def env_spec_page() -> str:
    """The class docstring of :class:`~uav_secure_env.env.DualUAVSecureEnv`, the environment's specification, as the
    Markdown it is written in (Gymnasium's style): its headings one level down, Sphinx roles in MyST's syntax."""
    import inspect

    from uav_secure_env.env import DualUAVSecureEnv

    text = inspect.cleandoc(DualUAVSecureEnv.__doc__)
    text = re.sub(r"^(#{1,5}) ", r"#\1 ", text, flags=re.M)
    return _ROLE.sub(lambda m: "{py:" + m.group(1) + "}`", text) + "\n"


_PACKAGE_TITLES = {"uav_secure_env": "The environment and physics (`uav_secure_env`)", "solvers": "The solver (`solvers`)",
                   "agents": "Agents, training and reports (`agents`)"}


def api_page(root: Path = ROOT) -> str:
    """One autodoc section per module of the three packages and their subpackages (``uav_secure_env.compiled_search``),
    found on disk: a new module is documented without an edit here."""
    lines: list[str] = []
    for package, title in _PACKAGE_TITLES.items():
        lines += [f"## {title}", ""]
        paths = sorted((root / package).glob("*.py")) + sorted((root / package).glob("*/[!_]*.py"))
        for path in paths:
            if path.stem in ("__init__", "__main__") or not (path.parent / "__init__.py").is_file():
                continue
            module = ".".join(path.relative_to(root).with_suffix("").parts)
            lines += [f"### `{module}`", "", "```{eval-rst}", f".. automodule:: {module}", "```", ""]
    return "\n".join(lines)


PAGES = {"api.md": api_page, "parameters.md": parameters_page, "policies.md": policies_page, "equations.md": equations_page,
         "env_spec.md": env_spec_page}


def write_pages(out: Path = DOCS / "_generated") -> None:
    out.mkdir(exist_ok=True)
    for name, page in PAGES.items():
        text = page()
        target = out / name
        if not target.exists() or target.read_text(encoding="utf-8") != text:  # unchanged files keep Sphinx's cache
            target.write_text(text, encoding="utf-8")


_TABLE_ROW = re.compile(r"^\s*\|.*\|\s*$")
_HEADING = re.compile(r"^(\s*)#{1,6} (.+)$")
_BARS = re.compile(r"(?<![`\\])\|([^|`\s][^|`]*)\|")


def markdown_docstring(lines: list[str]) -> None:
    """Docstrings written as Gymnasium writes its environments' (Markdown ``## Heading`` and ``| a | b |`` tables)
    made valid reStructuredText in place for autodoc: a heading becomes a rubric, a table a literal block as it reads
    in the source, and ``|x|`` outside a table is escaped (not a substitution)."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if _TABLE_ROW.match(line):
            indent = line[:len(line) - len(line.lstrip())]
            out += ["", f"{indent}::", ""]
            while i < len(lines) and _TABLE_ROW.match(lines[i]):
                out.append("    " + lines[i])
                i += 1
            out.append("")
            continue
        heading = _HEADING.match(line)
        if heading:
            out += ["", f"{heading.group(1)}.. rubric:: {heading.group(2)}", ""]
        else:
            out.append(_BARS.sub(r"\\|\1\\|", line))
        i += 1
    lines[:] = out


def setup(app):
    app.connect("builder-inited", lambda app: write_pages())
    app.connect("autodoc-process-docstring", lambda app, what, name, obj, options, lines: markdown_docstring(lines))
    return {"parallel_read_safe": True, "parallel_write_safe": True}
