#!/bin/bash
# Workers by hand: the batch script the Slurm launcher writes, for an API that cannot run
# sbatch itself (it runs outside the cluster, or under `--launcher local --workers 0`).
#   HOPPER_WORKER_TOKEN=… sbatch --export=ALL deploy/slurm/worker.sbatch http://head01:8080 [JOB_ID]
# With a JOB_ID the workers serve that job only and exit when it is finished; without one
# they lease any job's cases. They leave on their own when the queue has been empty for
# --idle-secs, or when the walltime left is shorter than the job's cases take.
#SBATCH --job-name=hopper-workers
#SBATCH --array=0-7
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=8
#SBATCH --time=12:00:00
#SBATCH --partition=compute
#SBATCH --output=hopper-%x-%A_%a.out
set -euo pipefail
export RUST_LOG="${RUST_LOG:-info}" NO_COLOR=1
API=${1:?usage: sbatch worker.sbatch API_URL [JOB_ID]}
args=(--api "$API" --threads "${SLURM_CPUS_PER_TASK:-1}" --idle-secs 120 \
      --walltime-margin-secs 120 --bed-dir /shared/hopper/beds)
if [ -n "${2:-}" ]; then args+=(--job "$2"); fi
exec /shared/opt/hopper/bin/hopper worker "${args[@]}"
