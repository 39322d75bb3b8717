"""Sphinx configuration of the uav-secure-env documentation site.

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (the ``docs`` extra; ``dev`` includes it), then open
``docs/_build/html/index.html``. ``tests/test_docs.py`` runs this build with warnings as errors.
"""

import importlib.util
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path[:0] = [str(DOCS.parent), str(DOCS / "_ext")]

project = "uav-secure-env"
author = "the uav-secure-env authors"
copyright = "2026, the uav-secure-env authors"
release = "0.1.0"

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax",
              "sphinx.ext.viewcode", "generated"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated", "leaderboard.json", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_inherit_docstrings = False  # gymnasium.Env.step's own docstring is not this environment's
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # a dataclass's Attributes section, not a second description of each field

# furo (the docs extra) where installed, else Sphinx's default theme
html_theme = "furo" if importlib.util.find_spec("furo") else "alabaster"
html_title = "uav-secure-env"
