# Jupyter Book 1.x configuration (build from the repository root: `make book`)
title: "ldpend: chaos and regularity in the double pendulum with Lagrangian descriptors"
author: ldpend developers
copyright: "2026"
only_build_toc_files: true
exclude_patterns: [".venv/*", "_build/*", "tests/*", "ldpend/*", "data/*", "benchmarks/*", ".pytest_cache/*", ".hypothesis/*", ".ci/*", "README.md", "**/.ipynb_checkpoints"]

execute:
  execute_notebooks: cache
  timeout: 1800
  allow_errors: false

bibtex_bibfiles:
  - book/references.bib

repository:
  url: https://github.com/ldpend/ldpend
  branch: main

html:
  use_repository_button: false

latex:
  # sphinx-jupyterbook-latex sets numfig = True for every builder, HTML included, and Sphinx would
  # then put its own running number before each caption ("Fig. 9 Figure 5."); the captions carry
  # the paper's figure numbers themselves, so the extension (used only for PDF builds) stays off
  use_jupyterbook_latex: false

sphinx:
  # MathJax 3 from the package sphinx-mathjax-offline (pyproject's `book` extra), copied into the
  # build's _static/mathjax: the formulas render with no network, not from a CDN
  extra_extensions:
    - sphinx-mathjax-offline
  config:
    mathjax_path: mathjax/tex-chtml.js
    html_show_copyright: true
    numfig: false
    bibtex_reference_style: author_year
    suppress_warnings: ["mystnb.unknown_mime_type"]
