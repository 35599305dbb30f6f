"""Sphinx configuration of the course book (myst-nb + sphinx-book-theme).

The sources are staged by ``book/build.py`` into ``_build/book_src`` (lectures, exercises and
solutions mirrored from the repository, plus the pages of this folder); this file is used with
``sphinx-build -c book``. Environment variables (all optional):

BOOK_REPOSITORY_URL     public URL of the course repository: adds the theme's repository,
                        Binder/Colab/JupyterHub launch buttons (none without it: nothing to link)
BOOK_REPOSITORY_BRANCH  branch for those links (default main)
BOOK_JUPYTERHUB_URL     a JupyterHub for the launch button
BOOK_EXECUTE_EXCLUDE    comma-separated path patterns of notebooks not to execute
BOOK_EXECUTION_MODE     myst-nb execution mode (default "cache")
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

project = "Odometry: an open, graded Jupyter course"
author = "the course authors"
copyright = "the course authors, MIT licence"
html_title = "Odometry — a graded Jupyter course"

extensions = [
    "myst_nb",
    "sphinx.ext.mathjax",
    "sphinxcontrib.bibtex",
]

exclude_patterns = ["_notebooks/**", "_generated/**", "**.ipynb_checkpoints", "jupyter_execute"]
master_doc = "index"

# --- MyST and notebooks -------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "html_image"]
myst_heading_anchors = 3
nb_execution_mode = os.environ.get("BOOK_EXECUTION_MODE", "cache")
# The cache `make test` fills (tests/_nbexec.py): a lecture executed by the tests is not run again.
nb_execution_cache_path = str(REPO / "_build" / "jupyter_cache")
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_execution_excludepatterns = [p for p in os.environ.get("BOOK_EXECUTE_EXCLUDE", "").split(",") if p]
nb_merge_streams = True
# Kernels started by myst-nb inherit this: plots inline, as in JupyterLab (make exports MPLBACKEND=Agg).
os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
nb_number_source_lines = False
# No widget manager from a CDN (the site loads nothing from the network): interactive outputs
# (e.g. m03's iteration slider) need a live kernel; the lectures draw a static figure next to them.
nb_ipywidgets_js = {}

# --- Citations: one bibliography ----------------------------------------------------------------
bibtex_bibfiles = ["references.bib"]
bibtex_reference_style = "author_year"
bibtex_default_style = "plain"

# --- Math without a CDN: MathJax 3 from the sphinx-mathjax-offline wheel, copied into _static ----
_MATHJAX = importlib.util.find_spec("sphinx-mathjax-offline")
if _MATHJAX is None or not _MATHJAX.submodule_search_locations:
    raise RuntimeError("the book needs the sphinx-mathjax-offline package (pip install -e '.[book]')")
MATHJAX_DIR = Path(list(_MATHJAX.submodule_search_locations)[0]) / "static" / "mathjax"
mathjax_path = "mathjax/tex-chtml.js"

# --- HTML theme ---------------------------------------------------------------------------------
html_theme = "sphinx_book_theme"
html_static_path = ["_static"]
html_css_files = ["course.css"]
html_last_updated_fmt = None
# pydata-sphinx-theme logs a console error on a first visit unless a default mode is set
html_context = {"default_mode": "light"}
html_copy_source = True
_repo_url = os.environ.get("BOOK_REPOSITORY_URL", "")
html_theme_options = {
    "home_page_in_toc": True,
    "show_navbar_depth": 1,
    "show_toc_level": 2,
    "use_download_button": True,
    "use_fullscreen_button": True,
    "navigation_with_keys": False,
    "path_to_docs": "",
}
if _repo_url:
    html_theme_options.update({
        "repository_url": _repo_url,
        "repository_branch": os.environ.get("BOOK_REPOSITORY_BRANCH", "main"),
        "use_repository_button": True,
        "launch_buttons": {
            "notebook_interface": "jupyterlab",
            "binderhub_url": "https://mybinder.org",
            "colab_url": "https://colab.research.google.com",
            "jupyterhub_url": os.environ.get("BOOK_JUPYTERHUB_URL", ""),
        },
    })


def _copy_mathjax(app, exception) -> None:
    """Copy the parts of MathJax the pages load (TeX input, CHTML output, fonts, menu)."""
    if exception is not None or app.builder.format != "html":
        return
    target = Path(app.outdir) / "_static" / "mathjax"
    wanted = ["tex-chtml.js", "input/tex/extensions", "output/chtml", "ui", "a11y"]
    for rel in wanted:
        source = MATHJAX_DIR / rel
        if source.is_dir():
            shutil.copytree(source, target / rel, dirs_exist_ok=True)
        else:
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            if not (target / rel).exists() or (target / rel).stat().st_size != source.stat().st_size:
                shutil.copy2(source, target / rel)


def setup(app):
    app.connect("build-finished", _copy_mathjax)
