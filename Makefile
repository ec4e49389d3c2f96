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

# the disorder-limited band with and without breakage beside the homogeneous runs, on 2 ranks
demo: $(STAMP)
	OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
	    mpirun --oversubscribe -n 2 $(PY) demos/disorder_limited.py

test: $(STAMP)
	$(PY) -m pytest -q tests

clean:
	rm -rf $(VENV) results build *.egg-info
