# croprow — newcomer entry points: `make demo` (sets up, runs the headless demo) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# torch==2.13.0 is the CPU build where pip finds its +cpu wheel (this project's machines, Python 3.11), else
# PyPI's, a CUDA build on Linux x86_64; TORCH_INDEX=https://download.pytorch.org/whl/cpu takes torch from
# PyTorch's CPU index; TORCH_REQ= (empty) keeps a torch installed beforehand (docs/user/install.md)
TORCH_REQ ?= torch==2.13.0
TORCH_INDEX ?=
# optional extras of pyproject.toml to install too, e.g. EXTRAS=cluster (Ray, for `experiment endurance --cluster`)
EXTRAS ?=
export GLIBC_TUNABLES ?= $(shell cat croprow_bringup/croprow_bringup/config/malloc.tunables)
export MUJOCO_GL ?= egl
export PYTHONDONTWRITEBYTECODE = 1

# `make test-fast`: the tests that start no DDS graph, render no simulator and take seconds, not tens of
# seconds (pytest markers, CONTRIBUTING.md)
FAST_MARKS ?= not graph and not sim and not slow
# python3.12 on PATH, else pyenv's (its shim answers only where 3.12 is the selected version)
PY312 ?= $(shell for c in python3.12 $$(pyenv root 2>/dev/null)/versions/3.12*/bin/python3.12; do \
	$$c -c "" 2>/dev/null && { echo $$c; break; }; done)
VENV312 ?= .venv312

.PHONY: setup test test-fast test-nograph test-py312 lint demo clean bench

setup: $(VENV)/.installed $(VENV)/.interfaces

$(VENV)/.installed: pyproject.toml requirements.txt
	@# headless MuJoCo rendering needs Mesa's EGL (present on these machines; installed when missing)
	@ldconfig -p | grep -q 'libEGL.so.1' || (apt-get update -qq && apt-get install -y -qq libegl1 libgl1-mesa-dri) \
		|| echo "warning: libEGL not found and could not be installed; the simulator will not render"
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools
	$(if $(strip $(TORCH_REQ)),$(BIN)/pip install --quiet "$(TORCH_REQ)" $(if $(strip $(TORCH_INDEX)),--index-url $(TORCH_INDEX)))
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	$(if $(strip $(EXTRAS)),$(BIN)/pip install --quiet --no-build-isolation -e ".[$(EXTRAS)]")
	@# each ROS package folder holds a same-named Python package; put the folders on sys.path so that
	@# running from the repository root imports them instead of namespace stand-ins
	$(BIN)/python -c "import sysconfig, pathlib; root = pathlib.Path.cwd(); pathlib.Path(sysconfig.get_paths()['purelib'], 'croprow_src.pth').write_text(''.join(f'{root / p}\n' for p in ('croprow_perception', 'croprow_control', 'croprow_sim', 'croprow_msgs_py', 'croprow_bringup')))"
	@touch $@

# croprow_interfaces (messages, the FollowRow action) built with CMake into the venv; needs cmake and a C/C++
# compiler. On apt ROS, colcon builds it instead
INTERFACE_SOURCES := $(wildcard croprow_interfaces/msg/*.msg croprow_interfaces/action/*.action) \
	croprow_interfaces/CMakeLists.txt croprow_interfaces/package.xml croprow_interfaces/build_into_venv.py
$(VENV)/.interfaces: $(VENV)/.installed $(INTERFACE_SOURCES)
	$(BIN)/python croprow_interfaces/build_into_venv.py --build-dir build/croprow_interfaces/$(notdir $(VENV))
	@touch $@

lint: setup
	$(BIN)/ruff check .

test: lint
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "$(FAST_MARKS)"

# the suite without DDS graphs, rendering kept: what `make test-py312` runs on a second Python beside the full
# suite on the first
test-nograph: setup
	$(BIN)/python -m pytest -q -m "not graph"

# Python 3.12 (Ubuntu 24.04's) in its own venv; skipped with a line where there is no python3.12
test-py312:
	@if [ -n "$(PY312)" ] && $(PY312) -c "" 2>/dev/null; then \
		$(MAKE) --no-print-directory test-nograph PY=$(PY312) VENV=$(VENV312); \
	else \
		echo "test-py312: skipped: no working python3.12 on this machine (give PY312=/path/to/python3.12)"; \
	fi

demo: setup
	$(BIN)/croprow demo --out demo_out

bench: setup
	$(BIN)/croprow bench perception

clean:
	rm -rf $(VENV) $(VENV312) build/croprow_interfaces demo_out eval_out .pytest_cache
