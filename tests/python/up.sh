#!/usr/bin/env bash
# The Python the tests read exports with (issue 20): pyarrow for the Parquet cases table
# (services/hopper-cli/tests/it/check_cases.py). Installs it with pip when missing; fails
# loudly when it cannot.
set -euo pipefail
if python3 -c "import pyarrow" 2>/dev/null; then
    echo "python: pyarrow $(python3 -c 'import pyarrow; print(pyarrow.__version__)')"
    exit 0
fi
echo "python: installing pyarrow"
python3 -m pip install --quiet pyarrow 2>/dev/null \
    || python3 -m pip install --quiet --break-system-packages pyarrow
python3 -c "import pyarrow; print('python: pyarrow', pyarrow.__version__)"
