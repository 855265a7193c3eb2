# A fresh machine needs only python3 (>= 3.10): every target builds .venv itself.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run test test-slow figures hard bench studies docs config-reference clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,docs]'
	touch $(DOCS_STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/dedae run configs/default.yaml -o outputs/default.h5
	$(BIN)/dedae plot outputs/default.h5 -o outputs/default_plots

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

hard: $(STAMP)
	$(BIN)/python -m pytest -q -m hard

figures: $(STAMP)
	$(BIN)/python -m dedae.studies.figures outputs/figures

studies: $(STAMP)
	$(BIN)/dedae sweep configs/study_fig12_fig15.yaml
	$(BIN)/dedae sweep configs/study_ramp_wide.yaml
	$(BIN)/dedae sweep configs/study_ramp_wide_p09.yaml

bench: $(STAMP)
	$(BIN)/dedae bench -o outputs/bench

# the site (outputs/site) with warnings as errors; docs/config.md is generated from the config schema
docs: $(DOCS_STAMP)
	$(BIN)/python -m dedae.io.reference --check docs/config.md
	$(BIN)/mkdocs build --strict

config-reference: $(STAMP)
	$(BIN)/python -m dedae.io.reference docs/config.md

clean:
	rm -rf $(VENV) outputs/*.h5 outputs/figures outputs/site
