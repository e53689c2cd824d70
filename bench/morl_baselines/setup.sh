#!/usr/bin/env bash
# Create bench/.venv-morl, the virtualenv of the morl-baselines side of the
# side-by-side benchmark (issue 23 item 4). It is separate from sfagents' own
# environment: morl-baselines is never a dependency of sfagents.
#
#   bash bench/morl_baselines/setup.sh            # create (if absent) and install
#   bash bench/morl_baselines/setup.sh --freeze   # also rewrite requirements.txt
#
# Installs pinned versions; requirements.txt beside this script records the full
# `pip freeze` of the environment this produced.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$(cd "$HERE/.." && pwd)/.venv-morl"
PY="${PYTHON:-python3}"

MORL_BASELINES_VERSION=1.3.0   # latest release on PyPI
MO_GYMNASIUM_VERSION=1.3.3     # the version sfagents' tests use; morl-baselines 1.3.0 needs >=1.3.0
TORCH_VERSION=2.13.0
# JAX side (morl-baselines' own JAX GPI-LS, `--impl jax`): the versions sfagents' environment has.
JAX_VERSION=0.10.2
FLAX_VERSION=0.12.8
OPTAX_VERSION=0.2.9

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip install --disable-pip-version-check)

# CPU-only torch: the PyTorch CPU index where reachable, else plain PyPI.
if ! "${PIP[@]}" --extra-index-url https://download.pytorch.org/whl/cpu "torch==${TORCH_VERSION}+cpu"; then
  "${PIP[@]}" "torch==${TORCH_VERSION}"
fi

# pycddlib==2.1.6 (pinned by morl-baselines, used by its linear support) is an sdist: it is
# compiled here with the system C compiler.
"${PIP[@]}" \
  "morl-baselines==${MORL_BASELINES_VERSION}" \
  "mo-gymnasium==${MO_GYMNASIUM_VERSION}" \
  "jax==${JAX_VERSION}" "jaxlib==${JAX_VERSION}" "flax==${FLAX_VERSION}" "optax==${OPTAX_VERSION}" \
  orbax-checkpoint

if [ "${1:-}" = "--freeze" ]; then
  "$VENV/bin/python" -m pip freeze --disable-pip-version-check > "$HERE/requirements.txt"
fi
echo "ready: $VENV"
