#!/usr/bin/env bash
# The balance_rig Python package in CI (.ci/run calls it after `cargo test
# --workspace`, which has built the daemon and the tools in target/debug):
# installs the package from the repository as a user would, runs its pytest
# suite against the real binaries, and executes the notebook headless.
#
# The package is built with the dev profile here, reusing the debug build
# that cargo test left (a user's `pip install ./tools/python` builds the
# optimised [profile.python]); set MATURIN_PEP517_ARGS to choose another.
set -euo pipefail
cd "$(dirname "$0")"
repo=$(cd ../.. && pwd)
started=$SECONDS

pip=(python3 -m pip install --quiet --disable-pip-version-check)
echo "== python: maturin, pytest, pandas, numpy, matplotlib, nbclient, ipykernel"
"${pip[@]}" maturin pytest pandas numpy matplotlib nbclient nbformat ipykernel
echo "== python: pip install ./tools/python"
export MATURIN_PEP517_ARGS=${MATURIN_PEP517_ARGS:---profile dev}
"${pip[@]}" --no-build-isolation --force-reinstall --no-deps "$repo/tools/python"
python3 -c "import balance_rig, sys; print('balance_rig from', balance_rig.__file__)"

export DAQ_BIN_DIR=${DAQ_BIN_DIR:-$repo/target/debug}
echo "== python: pytest tools/python/tests"
# Exit 5 (no test collected) fails like any other non-zero exit.
python3 -m pytest -q tests
echo "== python: the notebook, executed headless"
python3 "$repo/examples/notebooks/run_notebook.py" "$repo/examples/notebooks/paper.ipynb"
echo "== python: done in $((SECONDS - started)) s"
