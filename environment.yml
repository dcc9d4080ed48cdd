# conda env create -f environment.yml && conda activate ldpend
# Installs the same thing as `make test` / `make book`: ldpend from this checkout with its extras.
name: ldpend
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e .[test,book]
