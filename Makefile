# armtrack's two commands. From a fresh clone (Python ≥ 3.10, pip, gcc):
#   make demo   set up .venv and reproduce the paper's Section 5 (armtrack paper)
#   make test   set up .venv with the test extra and run the whole suite
#   make docs   build the documentation site into build/docs (warnings are errors)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test lint bench docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# after an install, one line says which sample period was built (compiled, or Python only and why)
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	@$(BIN)/armtrack --version | tail -n 1
	@touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@$(BIN)/armtrack --version | tail -n 1
	@touch $@

demo: $(VENV)/.installed
	$(BIN)/armtrack paper

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -n 2 --dist loadgroup

lint: $(VENV)/.installed-test
	$(BIN)/ruff check src tests

docs: $(VENV)/.installed-test
	$(BIN)/python -m sphinx -W --keep-going -b html docs build/docs
	@echo "open build/docs/index.html"

bench: $(VENV)/.installed
	$(BIN)/armtrack bench --force

clean:
	rm -rf $(VENV) armtrack-out
