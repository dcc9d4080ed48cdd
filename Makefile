# ldpend: `make test` and `make book` set up .venv (when missing or out of date) and then run.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PROFILE ?= book

.PHONY: test book bench clean help

help:
	@echo "make test    create .venv, install ldpend[test], run the test suite"
	@echo "make book    create .venv, install ldpend[book], build the HTML book into _build/html"
	@echo "make bench   run the engine benchmark (prints a table; minutes)"
	@echo "make clean   remove build outputs (keeps .venv)"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

$(VENV)/.installed-book: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[book]'
	touch $@

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest

book: $(VENV)/.installed-book
	LDPEND_PROFILE=$(PROFILE) $(BIN)/jupyter-book build . --builder html -W -n --keep-going

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf _build .pytest_cache
