"""Sphinx configuration of the hsmm_drake documentation (``sphinx-build -W docs docs/_build``).

Builds without the network: no intersphinx, no remote images. The API pages (``api/``), the file
formats' key tables and the command-line reference are generated at build time from the code
(``_ext/hsmm_docs.py``); the figures quoted in the text come from the JSON files in ``data/``,
each written by a named command (``data/README.md``).
"""

import importlib
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
if os.environ.get("HSMM_DRAKE_DOCS_SOURCE"):              # the tests build the worktree's package
    sys.path.insert(0, os.environ["HSMM_DRAKE_DOCS_SOURCE"])

import hsmm_drake  # noqa: E402

project = "hsmm_drake"
author = "the hsmm_drake authors"
copyright = "the hsmm_drake authors, BSD-3-Clause"
release = version = hsmm_drake.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "hsmm_docs",
]
# MathJax served from the built site itself (the docs extra installs it), so the equations render
# offline too; without it the pages fall back to MathJax's CDN.
try:
    importlib.import_module("sphinx-mathjax-offline")
    extensions.append("sphinx-mathjax-offline")
except ImportError:
    pass
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "data/README.md", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
# The systems document their ports and state as sections of their own.
napoleon_custom_sections = [("Input ports", "params_style"), ("Output ports", "params_style"),
                            ("Inputs", "params_style"), ("Outputs", "params_style"),
                            "Discrete state (group index: content)", "Discrete state", "State"]

# A reference to a name of this package that does not exist is an error (-W); names of other
# projects (numpy, pydrake, ...) are not resolved, since that would need their inventories.
nitpicky = True
# Private names (a base class, a kernel module) are not documented, so references to them stay
# unresolved on purpose.
nitpick_ignore_regex = [(r"py:.*", r"(?!hsmm_drake\.).*"), (r"py:.*", r"hsmm_drake(\.\w+)*\._\w+.*")]

html_theme = "furo"
html_title = f"hsmm_drake {release}"
html_static_path = ["_static"]
html_css_files = ["hsmm.css"]
