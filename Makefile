# ldpend: `make test` and `make book` set up .venv (when missing or out of date) and then run.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PROFILE ?= book

.PHONY: test book bench clean help

help:
	@echo "make test    create .venv, install ldpend[test], run the test suite"
	@echo "make book    create .venv, install ldpend[book], build the HTML book (PROFILE=book) into _build/book"
	@echo "make bench   run the engine benchmark (prints a table; minutes)"
	@echo "make clean   remove build outputs (keeps .venv)"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-test: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,book]'
	touch $@

$(VENV)/.installed-book: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[book]'
	touch $@

# unit, property and CLI tests; then every notebook under nbval at the test profile (the stored
# outputs are that profile's); then the book built at the test profile with warnings as errors, and
# every chapter of it opened in headless Chromium
test: $(VENV)/.installed-test
	$(BIN)/python -m pytest
	LDPEND_PROFILE=test $(BIN)/python -m pytest --nbval --nbval-current-env book/*.ipynb
	rm -rf _build/test
	LDPEND_PROFILE=test $(BIN)/jupyter-book build . --builder html --path-output _build/test -W -n --keep-going
	$(BIN)/python -m pytest -m browser tests/browser

# one output folder (and so one execution cache) per profile: a profile change re-executes
book: $(VENV)/.installed-book
	LDPEND_PROFILE=$(PROFILE) $(BIN)/jupyter-book build . --builder html --path-output _build/$(PROFILE) -W -n --keep-going
	@echo "HTML: _build/$(PROFILE)/_build/html/index.html"

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf _build .pytest_cache
