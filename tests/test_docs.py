"""The documentation site: it builds with warnings as errors, its generated tables say what the code holds, and every
equation label the code cites is mapped to the paper's number."""

from __future__ import annotations

import csv
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from uav_secure_env import Scenario, baselines

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAPER = ROOT.parent / "shared" / "paper" / "dual_uav_secure_underlay.tex"


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


generated = _module(DOCS / "_ext" / "generated.py", "docs_generated")
equation_map = _module(ROOT / "scripts" / "equation_map.py", "equation_map")


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    """Every page read, every docstring autodoc'ed and every reference resolved, with warnings as errors: Sphinx's
    ``dummy`` builder does all of ``html``'s work but the writing of the pages (20 s here instead of 40)."""
    out = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "dummy", "-d",
                          str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-4000:]
    doctrees = {p.stem for p in (tmp_path / "doctrees").glob("*.doctree")}
    assert {"index", "environment", "equations", "modelling", "api", "results", "changelog", "leaderboard"} <= doctrees
    assert "(16q)" in (DOCS / "_generated" / "equations.md").read_text(encoding="utf-8")
    assert ".. automodule:: uav_secure_env.plan\n" in (DOCS / "_generated" / "api.md").read_text(encoding="utf-8")


TEX = r"""
\section{System}
\begin{align}
  a = b \label{one}
\end{align}
\begin{subequations}
\begin{align}
  c &= d \label{twoa} \\
  e &= f \nonumber \\
  g &= h \label{twob}
\end{align}
\end{subequations}
\subsection{Parts}
% \begin{align} x \label{commented} \end{align}
\begin{align}\label{carried}
  p &= q \nonumber \\
  & + r
\end{align}
\begin{equation}
  s = t \label{four}
\end{equation}
\begin{align}
  u &= v \nonumber
\end{align}
\section{Next}
\begin{align}
  w = x \label{five}
\end{align}
"""


def test_equation_numbers_follow_latex():
    found, twice = equation_map.equations(TEX)
    got = {e.label: (e.number, e.section) for e in found}
    assert got == {"one": ("(1)", "I"), "twoa": ("(2a)", "I"), "twob": ("(2b)", "I"),
                   "carried": ("(3)", "I-A"), "four": ("(4)", "I-A"), "five": ("(5)", "II")}
    assert twice == []
    found, twice = equation_map.equations(TEX + r"\begin{equation} y \label{one} \end{equation}")
    assert twice == ["one"] and {e.label: e.number for e in found}["one"] == "(6)"  # the last definition wins


def _shipped_table() -> list[dict[str, str]]:
    with open(DOCS / "equations.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.skipif(not PAPER.is_file(), reason="the paper's LaTeX source is not beside this checkout")
def test_the_shipped_equation_table_is_the_papers(tmp_path):
    found, _ = equation_map.equations(PAPER.read_text(encoding="utf-8"))
    assert [(e.label, e.number, e.section, str(e.line)) for e in found] == [
        (r["label"], r["equation"], r["section"], r["tex_line"]) for r in _shipped_table()]


#: how the paper names its labels (p01q, sp41b, keda1, zhankai2, diaodu1, secure2lb, yySCA, ITnew1, Aconvex, Da, F1)
_LABEL_STYLE = re.compile(r"\b(p\d\d[a-z]|p\d\d|sp\d+[a-z]?|P\d\d[a-z]|keda\d|zhankai\d|diaodu\d|securerate\d|"
                          r"secure\d(?:lb)?|yySCA|speedxy|speedz|ITnew\d|[A-E]convex|jiaodusongchi\d?|juli\d|"
                          r"shuipingslack|lambdasca|expectedRk[UE]|D[a-f]|F\d)\b")


def test_every_label_the_code_cites_is_mapped():
    known = {row["label"] for row in _shipped_table()}
    cited = set()
    for package in generated.CITING_PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            cited |= set(_LABEL_STYLE.findall(path.read_text(encoding="utf-8")))
    assert cited, "the scan found no citation at all"
    assert cited <= known, f"labels cited in the code but missing from docs/equations.csv: {sorted(cited - known)}"
    where = generated.citations(labels=sorted(known))
    assert "uav_secure_env.physics.rate_gd_to_u_lower_bound" in where["keda1"]
    assert "uav_secure_env.physics.interference_at_pu" in where["IT"]  # a short label, cited as "(IT)"
    assert all(not part.startswith("_") for names in where.values() for name in names for part in name.split("."))


def test_short_labels_count_only_in_parentheses():
    pattern = generated._pattern("A")
    assert pattern.search("the linearised (A) of P2.3b") and pattern.search("(p01d, A)")
    assert not pattern.search("A GD is scheduled") and not pattern.search("Algorithm 1 (Alg. A1)")
    assert generated._pattern("keda1").search("its LoS bound keda1, with") is not None
    assert generated._pattern("keda1").search("keda12") is None


def test_the_parameter_table_is_the_scenarios():
    rows = [line for line in generated.parameters_page().splitlines()[2:]]
    entries = Scenario.describe()
    assert len(rows) == len(entries)
    defaults = json.loads(json.dumps(Scenario.paper_default().to_dict()))
    for row, entry in zip(rows, entries):
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        assert cells[0] == f"`{entry['key']}`"
        value = defaults
        for part in entry["key"].split("."):
            value = value[part]
        assert json.loads(cells[1]) == value


def test_the_policy_table_follows_the_registry():
    def plan(scenario):
        raise AssertionError("not played here")

    baselines.register("toy-docs", "a toy registered by the docs test", plan=plan)
    try:
        page = generated.policies_page()
        assert "| `toy-docs` | a toy registered by the docs test | no | no |" in page
        assert all(f"| `{name}` |" in page for name in baselines.names())
    finally:
        baselines.unregister("toy-docs")
    assert "toy-docs" not in generated.policies_page()


def test_the_readme_examples_run():
    """The README's Gymnasium and JAX examples, as printed there, run (the third needs a policy of the reader's)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2 and "gym.make" in blocks[0] and "DualUAVSecureJaxEnv" in blocks[1]
    for block in blocks[:2]:
        exec(compile(block.replace("print(", "(lambda *a: a)("), "README.md", "exec"), {})
    assert len(text.splitlines()) <= 200
