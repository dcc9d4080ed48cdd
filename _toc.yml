format: jb-book
root: book/intro
chapters:
  - file: book/formulation
  - file: book/equilibria
  - file: book/descriptors
  - file: book/indicators
  - file: book/thresholds
  - file: book/results
  - file: book/fits
  - file: book/validation
  - file: book/errata
  - file: book/reproducibility
  - file: book/references
