# fem_gouge entry point.  `make demo` runs the main demo, `make test` the test suite.
# Both first run tools/bootstrap.sh, which installs what is missing (Debian packages, the
# .venv with --system-site-packages, pip packages with numpy held to Debian's) and skips
# whatever is already done.
VENV := .venv
PY   := $(VENV)/bin/python
STAMP := $(VENV)/.bootstrap-stamp

.PHONY: setup demo test clean

setup: $(STAMP)

$(STAMP): pyproject.toml tools/bootstrap.sh
	bash tools/bootstrap.sh

demo: $(STAMP)
	$(VENV)/bin/fem-gouge run disorder-limited --out results/disorder-limited --force

test: $(STAMP)
	$(PY) -m pytest -q tests

clean:
	rm -rf $(VENV) results build *.egg-info
