"""Data-parallel training over torchrun's processes (PyTorch DDP, gloo on CPU).

    torchrun --standalone --nproc-per-node 2 -m stages.train --task stack
    # or train.nproc: 2 in params.yaml, and `python -m stages.train` launches torchrun itself

One process is the default and stays exactly today's loop (no process group, no wrapper, the
same seeds). With N processes (WORLD_SIZE set by torchrun):

- the global batch of step s is the same rows as one process's (`train.batch_size` windows from
  the (seed, epoch) permutation); rank r takes the r-th contiguous slice of them, so a run
  resumed at another N continues the same sample order, and the total batch is unchanged;
- the rest of step s's randomness (diffusion noise and timesteps, mirroring) is drawn after
  seeding with (seed, step, rank); rank 0's seed is one process's, the others' are offset;
- DDP averages the gradients, each rank's loss weighted by its share of the rows, so a step
  descends the global batch's mean loss, as one process does (up to that noise);
- every rank holds identical weights, EMA and optimiser state, so rank 0 alone saves
  checkpoints and the run folder (atomically), in the layout one process writes: a checkpoint
  resumes at any N. Only rank 0 draws progress bars and computes validation losses.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch
from torch import nn

RANK_SEED_STRIDE = 2**40  # rank r's step seeds are rank 0's + r * stride: never one of rank 0's


@dataclass(frozen=True)
class World:
    """This process's place among the training processes (rank 0 of 1 without torchrun)."""

    rank: int = 0
    size: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def world_from_env() -> World:
    """The world torchrun describes (WORLD_SIZE, RANK, MASTER_ADDR/PORT), joining its gloo process
    group once; World() when WORLD_SIZE is unset or 1. Non-zero ranks go quiet (OCRA_QUIET=1)."""
    size = int(os.environ.get("WORLD_SIZE", "1") or 1)
    if size <= 1:
        return World()
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("gloo")
    world = World(dist.get_rank(), dist.get_world_size())
    if not world.main:
        os.environ["OCRA_QUIET"] = "1"
    return world


def check_batch(batch_size: int, world: World) -> int:
    """Per-rank batch: the total batch split evenly, or a ValueError naming the param."""
    if batch_size % world.size:
        raise ValueError(f"train.batch_size: {batch_size} windows don't split evenly over {world.size} processes "
                         f"(the total batch stays train.batch_size; pick a multiple of {world.size})")
    return batch_size // world.size


def step_seed(seed: int, step: int, world: World) -> int:
    """The global RNG's seed for step `step` on this rank; rank 0's is one process's."""
    return seed * 1_000_003 + step + world.rank * RANK_SEED_STRIDE


def rank_rows(rows: torch.Tensor, world: World) -> tuple[torch.Tensor, float]:
    """This rank's slice of the step's global rows, and its loss weight (its share of the rows
    times N, so the gradient average is the global mean; 1.0 when the rows split evenly)."""
    if world.size == 1:
        return rows, 1.0
    if len(rows) < world.size:
        raise ValueError(f"a batch of {len(rows)} windows can't be split over {world.size} processes "
                         "(the dataset has fewer training windows than processes)")
    mine = rows.tensor_split(world.size)[world.rank]
    return mine, len(mine) * world.size / len(rows)


class _Loss(nn.Module):
    """The policy's diffusion loss as a forward, which DDP's gradient hooks need."""

    def __init__(self, policy: nn.Module) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.policy.compute_loss(batch)


def loss_function(policy: nn.Module, world: World) -> Callable[[Mapping[str, torch.Tensor]], torch.Tensor]:
    """compute_loss itself in one process; a DDP-wrapped one (gradients averaged) in several.
    DDP leaves `policy`'s parameters in place, so the optimiser, EMA and saving use them as is."""
    if world.size == 1:
        return policy.compute_loss
    from torch.nn.parallel import DistributedDataParallel

    # buffers (the normaliser's statistics) never change in training: nothing to broadcast
    return DistributedDataParallel(_Loss(policy), forward_sync_buffers=False)


def global_loss(loss: float, world: World) -> float:
    """The step's loss over the global batch (the weighted losses' mean across ranks)."""
    if world.size == 1:
        return loss
    import torch.distributed as dist

    t = torch.tensor([loss / world.size], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item())


def barrier(world: World) -> None:
    if world.size > 1:
        import torch.distributed as dist

        dist.barrier()


def torchrun_command(nproc: int, module: str, args: list[str]) -> list[str]:
    """`torchrun --standalone --nproc-per-node N -m module args...` with this interpreter."""
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}",
            "-m", module, *args]


def relaunch(nproc: int, module: str, args: list[str]) -> int:
    """Run `module` under torchrun with `nproc` processes; returns its exit status."""
    return subprocess.run(torchrun_command(nproc, module, args), check=False).returncode
