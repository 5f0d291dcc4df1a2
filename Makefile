# The two commands of the README. Each creates (or reuses) .venv and installs what it needs.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test run install clean

# compileall: an editable install compiles no bytecode, and PYTHONDONTWRITEBYTECODE (set on
# some machines) keeps Python from writing it at import; without it every `import launchjax`
# compiles its sources again (measured: 2.0 -> 1.75 s import).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,plot]"
	$(PY) -m compileall -q launchjax benchmarks
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile

run: $(STAMP)
	$(VENV)/bin/launchjax run $(ARGS)

clean:
	rm -rf $(VENV) out
