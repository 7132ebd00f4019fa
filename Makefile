# sprayplan: `make demo` runs the main job, `make test` the test suite. Each installs what it
# needs first: the Debian libraries Open3D needs (when missing), then .venv with the pinned
# dependencies and the project in editable mode.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
APT_LIBS := libusb-1.0-0 libgl1 libgomp1
# the report test opens report.html in headless Chromium
APT_TEST := chromium

.PHONY: demo test bench lint sysdeps testdeps clean train

demo: $(STAMP)
	$(BIN)/sprayplan demo --out out/demo
	@echo "open file://$(CURDIR)/out/demo/report.html in a browser"

# The suite runs in test files spread over up to 4 processes (pytest-xdist), each with one
# numerical thread: on 2 cores that took 7 min 17 s against 11 min 5 s in one process with
# the libraries' own threads (sixteenth session, the same 2-core machine).
TEST_JOBS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)
ONE_THREAD := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

test: $(STAMP) testdeps
	@$(ONE_THREAD) $(BIN)/python -m pytest -n $(TEST_JOBS) --dist loadfile; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

bench: $(STAMP)
	@for f in bench/[a-z]*.py; do m=$$(basename $$f .py); echo "== bench/$$m.py"; $(BIN)/python -m bench.$$m || exit 1; done

train: $(STAMP)
	$(BIN)/python -m training.train

lint: $(STAMP)
	$(BIN)/ruff check .

testdeps:
	@$(MAKE) --no-print-directory sysdeps APT_LIBS="$(APT_TEST)"

sysdeps:
	@if command -v dpkg >/dev/null 2>&1; then \
	  missing=""; for p in $(APT_LIBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	  if [ -n "$$missing" ]; then \
	    echo "installing system libraries:$$missing"; \
	    if [ "$$(id -u)" -eq 0 ]; then SUDO=; else SUDO=sudo; fi; \
	    $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	  fi; \
	fi

$(STAMP): pyproject.toml | sysdeps
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,train]'
	@touch $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache
