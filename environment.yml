# conda env create -f environment.yml && conda activate ldpend
# Installs the same thing as `make test` / `make book`: ldpend from this checkout with its extras,
# at the versions in constraints.txt.
name: ldpend
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -c constraints.txt
      - -e .[test,book]
