# Entry points: `make demo`, `make test` and `make lint`. All create .venv if missing and install
# the package with the pinned set-up in constraints.txt (torch 2.13.0, CPU).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint setup bench clean browser latex wheel-test

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml constraints.txt
	$(BIN)/pip install --quiet -c constraints.txt -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/imubench run --estimators gyro,acc,madgwick --datasets synthetic --out results/demo

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

# ruff with the rules and import order of pyproject.toml [tool.ruff]
lint: $(STAMP)
	$(BIN)/ruff check .

# Build the wheel, install it with constraints.txt in a fresh venv outside the checkout, and run
# the demo and one BROAD run (when ../shared/data has it) from there (.ci/wheel-smoke; CI runs it).
wheel-test:
	.ci/wheel-smoke

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) results/demo .imubench-cache

# Debian packages for the report tests (HTML report in headless Chromium, LaTeX tables with
# pdflatex + booktabs). Installed only when missing; needs root and apt-get (CI has both).
APT_INSTALL = apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends
browser:
	@if command -v chromium >/dev/null 2>&1; then echo "chromium: $$(command -v chromium)"; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then $(APT_INSTALL) chromium chromium-driver; \
	else echo "chromium: not installed (needs root and apt-get): the browser test will skip"; fi

latex:
	@if command -v pdflatex >/dev/null 2>&1; then echo "pdflatex: $$(command -v pdflatex)"; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then $(APT_INSTALL) texlive-latex-recommended; \
	else echo "pdflatex: not installed (needs root and apt-get): the LaTeX compile test will skip"; fi
