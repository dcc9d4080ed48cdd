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

sphinx:
  config:
    html_show_copyright: true
    numfig: false
    bibtex_reference_style: author_year
    suppress_warnings: ["mystnb.unknown_mime_type"]
