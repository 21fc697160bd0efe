#!/bin/bash
# UniMate training on N nodes x 8 H100, one process per GPU (JAX's SLURM default).
#
#   sbatch --nodes=1 launch/slurm.sbatch                       # the paper run: 8 GPUs, batch 256
#   sbatch --nodes=4 launch/slurm.sbatch --set train.batch_size=1024
#   CONFIG=configs/paper.py:bf16,dp_fsdp=8 DATA=/data/shards sbatch --nodes=2 launch/slurm.sbatch
#
# jax.distributed.initialize() reads SLURM_* (coordinator = first node of the job, port from the
# job id, process id = SLURM_PROCID, local GPU = SLURM_LOCALID), so no address is passed here;
# the trainer calls it whenever SLURM_NTASKS > 1. Extra arguments go to launch/train.py.
# Re-submitting the same WORKDIR resumes from its latest checkpoint (e.g. after a time limit).
#SBATCH --job-name=unimate-train
#SBATCH --ntasks-per-node=8
#SBATCH --gpus-per-node=8
#SBATCH --cpus-per-task=12
#SBATCH --time=24:00:00
#SBATCH --output=%x-%j.out
set -euo pipefail

CONFIG=${CONFIG:-configs/paper.py:bf16}
WORKDIR=${WORKDIR:-$PWD/runs/${SLURM_JOB_NAME}}
DATA=${DATA:-}
mkdir -p "$WORKDIR"

export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.9}
export NCCL_DEBUG=${NCCL_DEBUG:-WARN}
export PYTHONUNBUFFERED=1

# Every task sees the node's 8 GPUs and JAX uses GPU SLURM_LOCALID (no --gpu-bind: a bound task
# would see one GPU as device 0 while JAX asks for device SLURM_LOCALID).
srun --kill-on-bad-exit=1 \
  python launch/train.py --config "$CONFIG" --workdir "$WORKDIR" ${DATA:+--data "$DATA"} "$@"
