# Two commands on a fresh machine:  make demo  and  make test.
# Each creates .venv when missing and installs the package into it.
# The interpreter of .venv: the distribution's CPython 3.11 when it has
# venv, else python3. Debian's links the interpreter statically; pyenv's
# (--enable-shared: every call through libpython's PLT) ran the 1 kHz law,
# mostly Python arithmetic, 10-15 % slower here (README, Development).
# PYTHON=... overrides it; 3.11 because pylibfranka's wheel is for 3.11.
PYTHON ?= $(shell /usr/bin/python3.11 -c 'import venv, ensurepip' \
	2>/dev/null && echo /usr/bin/python3.11 || echo python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
OUT ?= out/demo

.PHONY: demo test test-slow bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/kinteach demo --out $(OUT)

# tools/ensure_chromium.sh: the browser test's headless Chromium, installed
# with apt-get when missing and we are root or have password-less sudo (a
# no-op when chromium is on PATH; otherwise that test is skipped).
test: $(STAMP)
	sh tools/ensure_chromium.sh
	$(PY) -m pytest

test-slow: $(STAMP)
	$(PY) -m pytest -m slow

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[test,bench]"
	$(PY) benchmarks/controller.py
	$(PY) benchmarks/topp.py
	$(PY) benchmarks/comparison.py
	$(PY) benchmarks/long_run.py
	$(PY) benchmarks/bad_input.py
	$(PY) benchmarks/safety.py
	$(PY) benchmarks/surfaces.py
	$(PY) benchmarks/detection.py
	$(PY) benchmarks/sweeps.py
	$(PY) benchmarks/robot_loop.py

clean:
	rm -rf $(VENV) out .pytest_cache
