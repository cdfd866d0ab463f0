# The two commands a new user types: `make demo` and `make test`.
# Every target sets up .venv on first use and reinstalls only when pyproject.toml changed.

PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# The CPU build of torch that lies on this machine's disk; install it before the rest so that
# the open range in pyproject.toml is already satisfied (else pip pulls a multi-GB CUDA build).
TORCH_SPEC ?= torch==2.13.0
export MUJOCO_GL ?= egl

.PHONY: demo test test-all bench docs lint setup clean policy

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev]"
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/smsl-train demo

test: $(STAMP)
	$(PY) -m pytest -m "not slow" tests

test-all: $(STAMP)
	$(PY) -m pytest tests

# Each script's figure lines also go to runs/bench/, and from there, with the machine and the
# date, into the table at the top of docs/benchmarks.md (bench/write_docs_table.py).
bench: $(STAMP)
	@mkdir -p runs/bench
	@for script in bench/bench_*.py; do echo "== $$script"; out=runs/bench/$$(basename $$script .py).txt; \
	  $(PY) $$script > $$out || exit 1; cat $$out; done
	$(PY) bench/write_docs_table.py runs/bench docs/benchmarks.md

# The shipped policy (policies/solo8_smsl): the smsl preset as it was before the gait clock's
# contact schedule and smoothness from the style raise on (the --set values give it back; 1,700
# iterations, about an hour on 2 cores), then packaged with its report, check, exports and videos
# (tools/ship_policy.py). Kept while the preset's seed 0 does not improve on it in every goal
# (docs/experiments/gait-quality.md).
POLICY_TRAIN := smsl-train train --preset smsl --size cpu --seed 0 --set env.gait_clock_hz=0 \
  --set amp.gait_schedule_raised=null --set "amp.switches_raised=[150,150]" \
  --set amp.smoothness_raised=null --set "env.rewards.smoothness_skills=[\"biped\",\"quadruped\"]"
policy: $(STAMP)
	rm -rf runs/policy-solo8_smsl
	$(VENV)/bin/$(POLICY_TRAIN) --out runs/policy-solo8_smsl
	$(PY) tools/ship_policy.py runs/policy-solo8_smsl policies/solo8_smsl --command '$(POLICY_TRAIN)'

# The user documentation (mkdocs.yml, docs/) into site/; --strict: a warning or broken link fails.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 DISABLE_MKDOCS_2_WARNING=true $(VENV)/bin/mkdocs build --strict

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The shipped expert clips: motions/*.mcap and motions/plots/*.png from motions/sources/*.toml,
# byte for byte (dataset_tools/keyframes/; docs/motions.md).
# The Cassi baseline's six gaits: motions/cassi/ from motions/sources/cassi/ (docs/cassi.md).
.PHONY: motions
motions: $(STAMP)
	$(PY) -m dataset_tools.cli keyframes motions/sources/*.toml --out-dir motions --plot-dir motions/plots
	$(PY) -m dataset_tools.cli keyframes motions/sources/cassi/*.toml --out-dir motions/cassi --plot-dir motions/cassi/plots

# The pictures of the motions in docs/ and the README (MuJoCo offscreen on the CPU; not byte-stable across machines).
.PHONY: motion-pictures
motion-pictures: $(STAMP)
	@for clip in motions/*.mcap; do \
	  $(PY) -m dataset_tools.cli preview $$clip -o docs/figures/motions/$$(basename $$clip .mcap).png \
	    --width 200 --height 150 --times 0 0.15 0.3 0.45 || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
