#!/usr/bin/env bash
# Campaign workers as a Slurm job array: each array task is one `ascent worker` that joins
# the coordinator's router and flies cases until the campaign has none left for it.
#
#   # on the host that runs the coordinator (reachable from the compute nodes):
#   ascent campaign launch/campaigns/table4.toml --cases 1000 --no-local-workers \
#       --listen tcp/0.0.0.0:7447
#   # then, from the login node:
#   sbatch --array=0-63 --export=ALL,ASCENT_ROUTER=tcp/<coordinator-host>:7447 \
#       deploy/slurm/workers.sbatch
#
# ASCENT_BIN is the ascent executable (default: `ascent` on PATH); ASCENT_IDLE_EXIT_S is how
# long a worker waits without a case before it ends (default 120 s), so the array finishes
# with the campaign. Each case is a child process of its worker, so one CPU per task.
#SBATCH --job-name=ascent-workers
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --output=ascent-worker-%A_%a.log
set -euo pipefail

: "${ASCENT_ROUTER:?set ASCENT_ROUTER to the endpoint of the coordinator, e.g. tcp/login1:7447}"
ascent=${ASCENT_BIN:-ascent}
job=${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-local}}
task=${SLURM_ARRAY_TASK_ID:-0}
work=${ASCENT_WORK_DIR:-${TMPDIR:-/tmp}/ascent-worker-$job-$task}

exec "$ascent" worker --connect "$ASCENT_ROUTER" --name "slurm-$job-$task" \
    --work-dir "$work" --idle-exit-s "${ASCENT_IDLE_EXIT_S:-120}"
