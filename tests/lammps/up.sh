#!/usr/bin/env bash
# LAMMPS for the cross-code test (issue 20, services/hopper-cli/tests/it/lammps_cli.rs):
# Debian's `lammps` (lmp, with the GRANULAR and PYTHON packages) and `python3-lammps` (the
# module the exported deck's driver imports). Installs them when missing (as root); fails
# loudly when it cannot.
set -euo pipefail
have() { command -v lmp >/dev/null && /usr/bin/python3 -c "import lammps" 2>/dev/null; }
if ! have; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "lammps: lmp or python3-lammps missing and not root: apt-get install lammps python3-lammps" >&2
        exit 1
    fi
    echo "lammps: installing Debian's lammps and python3-lammps"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q lammps python3-lammps >/dev/null 2>&1 \
        || { apt-get update -q >/dev/null && apt-get install -y -q lammps python3-lammps >/dev/null; }
fi
have || { echo "lammps: lmp or the lammps Python module is still missing" >&2; exit 1; }
help="$(lmp -h)"
grep -q "GRANULAR" <<<"$help" && grep -q "PYTHON" <<<"$help" \
    || { echo "lammps: this lmp lacks the GRANULAR or PYTHON package" >&2; exit 1; }
echo "lammps: $(sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - //p' <<<"$help")"
