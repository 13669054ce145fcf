#!/usr/bin/env bash
# The balance_rig Python package in CI. .ci/run calls it twice:
#
#   tools/python/ci.sh install   before `cargo test --workspace` (whose
#                                tests/tests/python_example.rs runs
#                                examples/python/live_state.py on it)
#   tools/python/ci.sh test      after it, with the daemon and the tools
#                                built in target/debug: the pytest suite
#                                against them, and the notebook headless
#
# (no argument: both). The package is built with the dev profile here,
# sharing the workspace's debug build; a user's `pip install ./tools/python`
# builds the optimised [profile.python]. MATURIN_PEP517_ARGS chooses another.
set -euo pipefail
cd "$(dirname "$0")"
repo=$(cd ../.. && pwd)
started=$SECONDS
what=${1:-all}
case $what in install | test | all) ;; *)
    echo "usage: ci.sh [install|test]" >&2
    exit 2
    ;;
esac

if [[ $what != test ]]; then
    pip=(python3 -m pip install --quiet --disable-pip-version-check)
    echo "== python: maturin, pytest, pandas, numpy, matplotlib, nbclient, ipykernel"
    "${pip[@]}" maturin pytest pandas numpy matplotlib nbclient nbformat ipykernel
    echo "== python: pip install ./tools/python"
    export MATURIN_PEP517_ARGS=${MATURIN_PEP517_ARGS:---profile dev}
    "${pip[@]}" --no-build-isolation --force-reinstall --no-deps "$repo/tools/python"
    (cd / && python3 -c "import balance_rig; print('balance_rig from', balance_rig.__file__)")
fi
if [[ $what != install ]]; then
    export DAQ_BIN_DIR=${DAQ_BIN_DIR:-$repo/target/debug}
    echo "== python: pytest tools/python/tests"
    # From the tests' folder, so that `import balance_rig` is the installed
    # package, not the source folder. Exit 5 (no test collected) fails.
    (cd tests && python3 -m pytest -q -p no:cacheprovider .)
    echo "== python: the notebook, executed headless"
    python3 "$repo/examples/notebooks/run_notebook.py" "$repo/examples/notebooks/paper.ipynb"
fi
echo "== python ($what): done in $((SECONDS - started)) s"
