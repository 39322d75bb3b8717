"""The paper's equation labels with their printed numbers and sections: ``docs/equations.csv``.

Run: ``python scripts/equation_map.py PAPER.tex [--out docs/equations.csv]``.

The code's docstrings cite the paper by its LaTeX labels (``p01q``, ``keda1``, ``zhankai2``, ``diaodu1``, ...), which a
reader without the source cannot look up. This reads the source once and writes, for every label of an equation, the
number IEEEtran prints for it and the section it sits in; the documentation's equation page joins that table with the
functions that cite each label (``docs/_ext/generated.py``). The paper is not part of the repository, so the table is
committed; ``tests/test_docs.py`` checks that every label the code cites is in it.

Numbering follows LaTeX's: every ``equation`` and every row of an ``align`` (rows split at ``\\\\``) takes the next
number unless it carries ``\\nonumber``/``\\notag``; inside ``subequations`` the rows are ``(12a)``, ``(12b)``, ... of
one number; a label in a row without a number names the environment's next numbered row. Sections are numbered as IEEEtran prints them (``III``, ``IV-B``). A label defined twice (the paper
defines ``expectedRkE`` twice) keeps its last definition, as LaTeX's references do, and the script says so.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from dataclasses import dataclass
from pathlib import Path

_ROMAN = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X")
_TOKEN = re.compile(r"\\(?:begin|end)\{(equation|align|subequations)\}|\\(?:sub)?section\*?\{|\\label\{([^}]*)\}"
                    r"|\\nonumber|\\notag|\\\\|(?<!\\)%")


@dataclass(frozen=True)
class Equation:
    label: str
    number: str
    section: str
    line: int


def _braced(text: str, start: int) -> tuple[str, int]:
    """The text of the ``{...}`` group whose opening brace is just before ``start``, and the index after it."""
    depth, i = 1, start
    while depth:
        depth += {"{": 1, "}": -1}.get(text[i], 0)
        i += 1
    return text[start:i - 1], i


def equations(tex: str) -> tuple[list[Equation], list[str]]:
    """Every labelled equation of ``tex`` in order, and the labels defined more than once."""
    found: dict[str, Equation] = {}
    twice: list[str] = []
    number, sub, in_sub = 0, 0, False
    env: str | None = None
    row_labels: list[tuple[str, int]] = []
    row_numbered = True
    section = subsection = 0
    section_name = ""

    def end_row() -> None:
        nonlocal number, sub, row_labels, row_numbered
        if env is None:
            return
        if row_numbered:
            if in_sub:
                sub += 1
                printed = f"({number}{chr(ord('a') + sub - 1)})"
            else:
                number += 1
                printed = f"({number})"
            for label, line in row_labels:
                if label in found:
                    twice.append(label)
                found[label] = Equation(label, printed, section_name, line)
            row_labels = []
        row_numbered = True  # (a label in an unnumbered row names the next numbered row, as amsmath's does)

    i = 0
    while (m := _TOKEN.search(tex, i)) is not None:
        token, i = m.group(0), m.end()
        line = tex.count("\n", 0, m.start()) + 1
        if token == "%":  # a comment runs to the end of its line
            i = tex.find("\n", i) if "\n" in tex[i:] else len(tex)
        elif token.startswith(("\\section", "\\subsection")):
            _, i = _braced(tex, i)
            if token.startswith("\\section"):
                section, subsection = section + 1, 0
                section_name = _ROMAN[section - 1]
            else:
                subsection += 1
                section_name = f"{_ROMAN[section - 1]}-{chr(ord('A') + subsection - 1)}"
        elif m.group(1):
            name, begins = m.group(1), token.startswith("\\begin")
            if name == "subequations":
                in_sub = begins
                if begins:
                    number, sub = number + 1, 0
            elif begins:
                env, row_labels, row_numbered = name, [], True
            else:
                end_row()
                env = None
        elif m.group(2) is not None:
            if env is not None:
                row_labels.append((m.group(2), line))
        elif token in ("\\nonumber", "\\notag"):
            row_numbered = False
        elif token == "\\\\" and env == "align":
            end_row()
    return sorted(found.values(), key=lambda e: e.line), sorted(set(twice))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/equation_map.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("tex", type=Path, help="the paper's LaTeX source")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "equations.csv")
    args = parser.parse_args(argv)
    found, twice = equations(args.tex.read_text(encoding="utf-8"))
    for label in twice:
        print(f"note: \\label{{{label}}} is defined twice in {args.tex.name}; its last definition is kept",
              file=sys.stderr)
    with open(args.out, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(("label", "equation", "section", "tex_line"))
        writer.writerows((e.label, e.number, e.section, e.line) for e in found)
    print(f"{len(found)} labelled equations -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
