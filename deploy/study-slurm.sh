#!/usr/bin/env bash
# The paper's study as a Slurm array: 16 tasks, each one shard, then one merge job.
#
#   sbatch deploy/study-slurm.sh            # the shards
#   sbatch --dependency=afterok:JOBID --wrap \
#     'driftfleet study merge --out runs/study-paper runs/study-shards/*'   # then the merge
#
# Each task writes its own folder; a task that is killed or pre-empted resumes where it
# stopped when resubmitted (finished runs are kept, a half-written one is redone).
#SBATCH --job-name=driftfleet-study
#SBATCH --array=1-16
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=02:00:00
set -euo pipefail
driftfleet study paper \
  --shard "${SLURM_ARRAY_TASK_ID}/16" \
  --jobs "${SLURM_CPUS_PER_TASK}" \
  --out "runs/study-shards/${SLURM_ARRAY_TASK_ID}"
