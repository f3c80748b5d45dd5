# croprow — newcomer entry points: `make demo` (sets up, runs the headless demo) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# CPU build of torch by default; a GPU user sets TORCH_REQ to their own torch requirement (or to empty).
TORCH_REQ ?= torch==2.13.0
export GLIBC_TUNABLES ?= $(shell cat croprow_msgs_py/croprow_msgs_py/config/malloc.tunables)
export MUJOCO_GL ?= egl
export PYTHONDONTWRITEBYTECODE = 1

.PHONY: setup test lint demo clean bench

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml requirements.txt
	@# headless MuJoCo rendering needs Mesa's EGL (present on these machines; installed when missing)
	@ldconfig -p | grep -q 'libEGL.so.1' || (apt-get update -qq && apt-get install -y -qq libegl1 libgl1-mesa-dri) \
		|| echo "warning: libEGL not found and could not be installed; the simulator will not render"
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools
	$(if $(strip $(TORCH_REQ)),$(BIN)/pip install --quiet "$(TORCH_REQ)")
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	@# each ROS package folder holds a same-named Python package; put the folders on sys.path so that
	@# running from the repository root imports them instead of namespace stand-ins
	$(BIN)/python -c "import sysconfig, pathlib; root = pathlib.Path.cwd(); pathlib.Path(sysconfig.get_paths()['purelib'], 'croprow_src.pth').write_text(''.join(f'{root / p}\n' for p in ('croprow_perception', 'croprow_control', 'croprow_sim', 'croprow_msgs_py')))"
	@touch $@

lint: setup
	$(BIN)/ruff check .

test: lint
	$(BIN)/python -m pytest -q

demo: setup
	$(BIN)/croprow demo --out demo_out

bench: setup
	$(BIN)/croprow bench perception

clean:
	rm -rf $(VENV) demo_out eval_out .pytest_cache
