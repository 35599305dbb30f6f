# The course's commands. `make lab` and `make test` each do all set-up from a fresh clone.
# Without make, see "Manual setup" in README.md.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(CURDIR)/$(VENV)/bin
JOBS ?= 2
ASSIGNMENT ?=
LAB_ARGS ?=
PYTEST_ARGS ?=

# nbgrader runs `alembic`, and notebooks find the venv's tools, through PATH.
export PATH := $(BIN):$(PATH)
# The simulator's sequences are generated on first use into this cache (git-ignored).
export ODOLIB_DATA ?= $(CURDIR)/.odolib-data
export MPLBACKEND ?= Agg

# Jupyter refuses to run as root unless told; CI and containers run as root.
ALLOW_ROOT := $(if $(filter 0,$(shell id -u)),--allow-root,)

STAMP := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)

.PHONY: setup data results lab test test-fast release autograde feedback clean help book book-serve integrity sandbox

help:
	@echo "make lab        open JupyterLab on the course (sets up .venv on first use)"
	@echo "make test       run every test: library, data, notebooks, nbgrader pipeline"
	@echo "make data       generate the simulator's named sequences into ODOLIB_DATA (make test does it first)"
	@echo "make results    LiDAR odometry runs by odolib and KISS-ICP: the campus-drive loop, campus-drive-skewed, tunnel-drive (cached; m03, book)"
	@echo "make test-fast  the tests that execute no notebook (a quick check while editing)"
	@echo "make book       build the self-study book into _build/html (reuses the lecture runs of make test)"
	@echo "make book-serve serve the built book on http://127.0.0.1:8000 (BOOK_PORT=...)"
	@echo "make release    regenerate exercises/ from solutions/ with nbgrader"
	@echo "make autograde ASSIGNMENT=m00_foundations   grade course/submitted/*/ASSIGNMENT in the sandbox,"
	@echo "               JOBS=N workers [SHARD=K/M] [FORCE=1] [UNSANDBOXED=1]; writes course/integrity/;"
	@echo "               the first run creates course/.course-secret (per-student hidden cases): keep it"
	@echo "make integrity ASSIGNMENT=m00_foundations   the integrity report alone (course/integrity/)"
	@echo "make sandbox    can grading kernels be sandboxed here? (and the limits in force)"
	@echo "make feedback  ASSIGNMENT=m00_foundations   HTML feedback into course/feedback/"
	@echo "make clean      remove build and test artifacts (keeps .venv, the gradebook, submissions)"

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,book]'
	rm -f $(VENV)/.installed-*
	touch $@

setup: $(STAMP)

lab: setup
	$(BIN)/jupyter lab --ServerApp.root_dir=$(CURDIR) $(ALLOW_ROOT) $(LAB_ARGS)

# Every named sequence of the simulator, generated once into $(ODOLIB_DATA) (later runs read the
# cache); make test does this first so that no lecture's time budget pays for data generation.
data: setup
	@$(BIN)/python -c "from odolib.sim.sequences import list_sequences; print(*list_sequences(), sep='\n')" \
	  | xargs -P $(JOBS) -I NAME sh -c 'start=$$(date +%s); "$(BIN)/odolib" data path NAME >/dev/null \
	      && echo "data: NAME ready ($$(( $$(date +%s) - start )) s)"'
	@$(BIN)/python -m odolib.autograde.warm

# The whole 536 m campus-drive loop through odolib's LiDAR odometry and through KISS-ICP, and the
# 40 s of campus-drive-skewed through both with and without deskewing, and tunnel-drive through
# both, $(JOBS) at a time, cached
# in $(ODOLIB_DATA)/.results (several minutes on first use, then instant): the m03 lecture and the
# book show them, and tests check m03's drift goals on them.
results: data
	@printf '%s\n' "campus-drive odolib" "campus-drive kiss-icp" "campus-drive-skewed odolib" \
	  "campus-drive-skewed odolib-deskew" "campus-drive-skewed kiss-icp" "campus-drive-skewed kiss-icp-deskew" \
	  "tunnel-drive odolib" "tunnel-drive kiss-icp" \
	  | xargs -P $(JOBS) -L 1 sh -c '"$(BIN)/odolib" lidar "$$0" --method "$$1"'

test: setup data results
	$(BIN)/python -m pytest -n $(JOBS) --dist loadgroup --durations=15 $(PYTEST_ARGS)

test-fast: setup
	$(BIN)/python -m pytest -n $(JOBS) -m "not notebook" $(PYTEST_ARGS)

# The book: book/build.py stages the notebooks into _build/book_src and runs Sphinx (book/conf.py).
book: setup results
	$(BIN)/python book/build.py $(if $(BOOK_ARGS),-- $(BOOK_ARGS),)

BOOK_PORT ?= 8000
book-serve:
	@test -f _build/html/index.html || { echo "no book yet: run make book"; exit 2; }
	$(BIN)/python -m http.server $(BOOK_PORT) --bind 127.0.0.1 --directory _build/html

release: setup
	cd course && for a in $$(ls ../solutions); do \
	  $(BIN)/nbgrader generate_assignment $$a --force || exit 1; done

autograde: setup
	@test -n "$(ASSIGNMENT)" || { echo "usage: make autograde ASSIGNMENT=m00_foundations"; exit 2; }
	cd course && $(BIN)/python -m odolib.autograde.shard $(ASSIGNMENT) --jobs $(JOBS) \
	  $(if $(SHARD),--shard $(SHARD)) $(if $(FORCE),--force) $(if $(UNSANDBOXED),--unsandboxed)

integrity: setup
	@test -n "$(ASSIGNMENT)" || { echo "usage: make integrity ASSIGNMENT=m00_foundations"; exit 2; }
	cd course && $(BIN)/python -m odolib.autograde.integrity $(ASSIGNMENT)

sandbox: setup
	$(BIN)/python -m odolib.autograde.sandbox

feedback: setup
	@test -n "$(ASSIGNMENT)" || { echo "usage: make feedback ASSIGNMENT=m00_foundations"; exit 2; }
	cd course && $(BIN)/nbgrader generate_feedback $(ASSIGNMENT)

clean:
	rm -rf _build test-artifacts .pytest_cache .hypothesis
	find . -name __pycache__ -prune -not -path "./$(VENV)/*" -exec rm -rf {} +
	find . -name .ipynb_checkpoints -prune -not -path "./$(VENV)/*" -exec rm -rf {} +
