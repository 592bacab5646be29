"""Sphinx configuration of the torchrl_robust site.

Build (offline, warnings are errors): ``sphinx-build -W --keep-going -b html docs docs/_build/html``.
``tests/test_docs.py`` runs the same build.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

import torchrl_robust  # noqa: E402

project = "torchrl_robust"
author = "torchrl_robust developers"
copyright = "2026, torchrl_robust developers"
release = torchrl_robust.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_nb",  # Markdown pages (MyST) and the notebooks
    "trr_docs",  # docs/_ext: the generated config reference, the API's completeness checks
]

exclude_patterns = [
    "_build",
    # the studies (docs/results/) are pages of the site where they are: their READMEs, designs and
    # generated reports; not the templates the reports are made from, nor the record's job folders
    "results/**/*.template.md",
    "results/*/record/*/**",
]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb", ".rst": "restructuredtext"}
root_doc = "index"

# every cross-reference must resolve; the types of other libraries cannot (no intersphinx: the build is
# offline), so these, and only these, are let through
nitpicky = True
nitpick_ignore_regex = [
    # third-party and standard-library types in signatures and docstrings
    (
        r"py:.*",
        r"(torch|tensordict|torchrl|numpy|np|scipy|pandas|omegaconf|hydra|matplotlib|gymnasium|mujoco|"
        r"wandb|submitit|joblib|tqdm|pathlib|collections|typing|dataclasses|enum|logging|string|os|"
        r"concurrent|contextlib|subprocess|threading|types|signal|argparse|io|numbers)(\.\w+)*",
    ),
    # the package's private helpers in a public signature (``stop: _StopFlag``) are not documented
    (r"py:class", r"(torchrl_robust\.[\w.]*\.)?_\w+"),
    # names that typing writes without their module
    (
        r"py:.*",
        r"(Path|Any|Callable|Iterable|Iterator|Mapping|Sequence|TensorDictBase|Tensor|DictConfig|LossModule)",
    ),
]

# autodoc: Google docstrings (napoleon); signatures keep their type hints; members in source order
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "signature"
autodoc_inherit_docstrings = False  # a method without its own docstring is an error, not torch's text
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
add_module_names = False
python_maximum_signature_line_length = 100

# notebooks: stored without outputs (nbstripout) and rendered as they are, not executed here:
# tests/test_notebooks.py executes both (fast mode) in the test suite already
nb_execution_mode = "off"
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# math renders offline: MathJax from the site itself (trr_docs copies it there), not from a CDN
mathjax_path = "mathjax/tex-chtml.js"

html_theme = "furo"
html_title = f"torchrl_robust {release}"
html_static_path = ["_static"]
html_css_files = ["wide.css"]
html_show_sourcelink = False
html_theme_options = {"navigation_with_keys": True}
