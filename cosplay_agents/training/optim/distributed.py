"""Data-parallel GRPO across processes: ``accelerate launch`` (or ``torchrun``) and torch DDP.

:class:`DataParallel` is what :class:`~cosplay_agents.training.optim.grpo.GRPOTrainer` uses when it
runs in one of several processes. Every process holds a full replica of the base model and
the five adapters, receives the same global batch, and trains on its own shard of it; the
gradients of the adapter being trained are averaged by ``torch.nn.parallel.
DistributedDataParallel`` so every replica takes the same optimiser step, which equals the
one-process step on the whole batch. The choices, and why:

* **Advantages before sharding.** Group-relative advantages need the whole group, so every
  process computes them on the whole global batch (the same numbers everywhere) and only then
  takes its shard. A group may then be split across processes: each sample's loss term
  depends only on its own tokens and advantage, so nothing else needs the group.
* **Shards balanced by length.** Samples are dealt longest first to the least-loaded process
  (ties to the lowest rank), the same on every process with no communication; a rank's shard
  may be empty (fewer samples than processes).
* **Loss scaled to the global token count.** The one-process loss is a token mean over the
  whole batch. Every process divides its own tokens' sum by the *global* token count and
  multiplies by the number of processes, so DDP's average of the gradients is exactly the
  one-process gradient (up to float rounding of a different summation order).
* **One DDP per adapter, not ``find_unused_parameters``.** Only one of the five adapters
  trains in a step. A DDP built over all of them would wait, at every backward, for gradients of
  four adapters that never get one (a stall, or an error), unless ``find_unused_parameters=True``,
  which walks the autograd graph after every forward and all-reduces the four idle adapters' zero
  buckets too (5x the traffic). Instead one DDP is built per adapter, lazily, the first time it
  trains, while only its LoRA weights require grad (:meth:`AdapterModel.activate
  <cosplay_agents.training.optim.adapters.AdapterModel.activate>`): DDP registers exactly those
  weights, all of them are used by every forward, so the reducer never waits and sends one adapter's
  gradients only. The five wrappers share the one model.
* **One synchronised backward per optimiser step.** Minibatches accumulate under
  ``no_sync`` and only the last one of each epoch all-reduces (what DDP does for gradient
  accumulation), so ranks with different numbers of minibatches stay in step; a rank whose
  shard is empty runs one zero-weight pass (an empty completion mask: exact zero gradients)
  so it still joins the all-reduce. Clipping and the AdamW step then see identical gradients
  on every rank, and the replicas stay identical.
* **The batch must agree.** A digest of the batch is all-gathered before an update; ranks that
  were handed different batches raise instead of training on an average of different data.

Only DDP is supported: FSDP or DeepSpeed (``accelerate launch --use_fsdp`` / ``--use_deepspeed``)
is refused with a clear error. A LoRA update keeps the base frozen, so what FSDP would shard is
the base's weights; an 8B base in bf16 (16 GB) fits one 80 GB GPU with DDP.
"""

from __future__ import annotations

import hashlib
import inspect
import os
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from datetime import timedelta
from typing import Any

__all__ = ["DataParallel", "shard_indices"]

#: accelerate launch flags that select an engine other than DDP, by the variable they set.
_REFUSED_ENGINES = {
    "ACCELERATE_USE_FSDP": "FSDP (--use_fsdp)",
    "ACCELERATE_USE_DEEPSPEED": "DeepSpeed (--use_deepspeed)",
    "ACCELERATE_USE_MEGATRON_LM": "Megatron-LM (--use_megatron_lm)",
}


def _flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in {"1", "true", "yes", "on"}


def shard_indices(lengths: Sequence[int], world: int, rank: int) -> list[int]:
    """The indices of ``lengths`` that process ``rank`` of ``world`` trains on, ascending.

    Longest first, each to the process with the smallest total so far (ties: lowest rank):
    the same partition on every process, with per-process totals within one sample's length
    of each other.

    Raises:
        ValueError: ``world`` < 1 or ``rank`` outside ``0 .. world - 1``.
    """
    if world < 1 or not 0 <= rank < world:
        raise ValueError(f"rank must be in 0..{world - 1} for {world} process(es), got {rank}")
    load = [0] * world
    mine: list[int] = []
    for i in sorted(range(len(lengths)), key=lambda i: (-lengths[i], i)):
        target = min(range(world), key=lambda r: (load[r], r))
        load[target] += lengths[i]
        if target == rank:
            mine.append(i)
    return sorted(mine)


class DataParallel:
    """The processes of one data-parallel run, as ``accelerate`` set them up.

    Build it with :meth:`from_environment` (``None`` in a single process, so one-process
    training takes exactly the code path it always took).

    Args:
        state: the ``accelerate.PartialState`` of this process (process group initialised).
    """

    def __init__(self, state: Any) -> None:
        self.state = state
        self.world: int = int(state.num_processes)
        self.rank: int = int(state.process_index)
        self.device: Any = state.device
        self._wrapped: dict[str, Any] = {}

    @classmethod
    def from_environment(cls, timeout_s: float | None = None) -> DataParallel | None:
        """The run's processes when launched by ``accelerate launch`` / ``torchrun``, else ``None``.

        ``WORLD_SIZE`` (set by both launchers) above 1 means several processes. On a machine
        without an accelerator (or with ``ACCELERATE_USE_CPU`` set) the processes run on the
        CPU over gloo; otherwise accelerate picks the device of the local rank and NCCL.
        ``timeout_s`` bounds how long a collective waits for the other ranks (the backend's
        default otherwise): raise it when rank 0 alone plays long rollouts between updates.
        It applies only if this call is the one that sets up the process group.

        Raises:
            ValueError: the launch selected FSDP, DeepSpeed or Megatron-LM (only DDP is
                supported), or accelerate could not set up the processes ``WORLD_SIZE`` names.
        """
        if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
            return None
        refused = [what for var, what in _REFUSED_ENGINES.items() if _flag(var)]
        if refused:
            raise ValueError(
                f"GRPOTrainer synchronises LoRA gradients with DDP; {', '.join(refused)} is not "
                "supported: launch with `accelerate launch --multi_gpu --num_processes N` "
                "(DDP) instead"
            )
        import torch  # optional `local` extra (torch), loaded on use
        from accelerate import PartialState  # optional `local` extra, loaded on use

        accel = getattr(torch, "accelerator", None)
        available = accel.is_available() if accel is not None else torch.cuda.is_available()
        extra = {} if timeout_s is None else {"timeout": timedelta(seconds=timeout_s)}
        state = PartialState(cpu=_flag("ACCELERATE_USE_CPU") or not available, **extra)
        if state.num_processes != int(os.environ["WORLD_SIZE"]):
            raise ValueError(
                f"WORLD_SIZE={os.environ['WORLD_SIZE']} but accelerate set up "
                f"{state.num_processes} process(es) ({state.distributed_type}); launch with "
                "`accelerate launch --multi_gpu --num_processes N` or `torchrun`"
            )
        return cls(state)

    @property
    def is_main(self) -> bool:
        """Whether this is rank 0 (the process that writes files and logs)."""
        return self.rank == 0

    def check_device(self, model: Any) -> None:
        """Refuse a model whose weights are not on this process's device.

        Raises:
            ValueError: e.g. every rank's model on ``cuda:0``; the message names the device.
        """
        here = model.device
        want = self.device
        indexed = want.type != "cpu" and want.index is not None  # accelerate says cpu:0
        if here.type != want.type or (indexed and here.index != want.index):
            raise ValueError(
                f"rank {self.rank}'s model is on {here}, but this process's device is {want}: "
                "load it with device=DataParallel.from_environment().device (accelerate sets "
                "one device per rank)"
            )

    def shard(self, lengths: Sequence[int]) -> list[int]:
        """Indices of a global batch (of samples with these lengths) that this rank trains on."""
        return shard_indices(lengths, self.world, self.rank)

    def agree(self, what: str, text: str) -> None:
        """Check that every rank passed the same ``text`` (a description of its batch).

        Raises:
            RuntimeError: some ranks differ; the message names them.
        """
        import torch  # optional `local` extra (torch), loaded on use
        import torch.distributed as dist  # optional `local` extra (torch), loaded on use

        digest = int.from_bytes(hashlib.blake2b(text.encode(), digest_size=7).digest(), "big")
        mine = torch.tensor([digest], dtype=torch.long, device=self.device)
        every = [torch.zeros_like(mine) for _ in range(self.world)]
        dist.all_gather(every, mine)
        values = [int(t.item()) for t in every]
        if len(set(values)) > 1:
            odd = [r for r, v in enumerate(values) if v != values[0]]
            raise RuntimeError(
                f"ranks {odd} were given a different {what} than rank 0; every process must "
                "pass the same global batch (broadcast it from rank 0 with DataParallel.broadcast)"
            )

    def sum(self, values: Sequence[float]) -> list[float]:
        """Element-wise sum of ``values`` over the ranks (float64)."""
        import torch  # optional `local` extra (torch), loaded on use
        import torch.distributed as dist  # optional `local` extra (torch), loaded on use

        t = torch.tensor(list(values), dtype=torch.float64, device=self.device)
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return [float(v) for v in t.tolist()]

    def broadcast(self, obj: Any, src: int = 0) -> Any:
        """``obj`` of rank ``src`` on every rank (picklable objects, e.g. a list of samples)."""
        import torch.distributed as dist  # optional `local` extra (torch), loaded on use

        box = [obj if self.rank == src else None]
        dist.broadcast_object_list(box, src=src, device=self.device)
        return box[0]

    def barrier(self) -> None:
        """Wait until every rank gets here."""
        self.state.wait_for_everyone()

    def wrap(self, adapter: str, scorer: Any) -> Any:
        """The DDP of ``adapter`` over ``scorer``, built the first time it trains.

        Call it right after ``activate(adapter)``: DDP registers the parameters that require
        grad when it is built, which must be that adapter's LoRA weights only. The first
        wrapper broadcasts rank 0's weights (all of them, base and five adapters) so the
        replicas start identical; later ones skip that, the replicas having stayed identical.
        """
        if adapter in self._wrapped:
            return self._wrapped[adapter]
        from torch.nn.parallel import DistributedDataParallel as DDP  # optional `local` extra

        accepted = inspect.signature(DDP).parameters
        kwargs: dict[str, Any] = {"find_unused_parameters": False}
        # The buffers (rotary tables) are constants: no broadcast at every forward, which
        # would also be a collective the no_sync minibatches must not issue unevenly.
        if "forward_sync_buffers" in accepted:
            kwargs["forward_sync_buffers"] = False
        else:  # torch < 2.13
            kwargs["broadcast_buffers"] = False
        if "init_sync" in accepted:
            kwargs["init_sync"] = not self._wrapped
        ids = [self.device.index] if self.device.type == "cuda" else None
        self._wrapped[adapter] = DDP(scorer, device_ids=ids, **kwargs)
        return self._wrapped[adapter]

    @staticmethod
    def accumulate(ddp: Any, *, sync: bool) -> AbstractContextManager[Any]:
        """Context of one minibatch: ``no_sync`` unless it is the epoch's last (``sync``)."""
        return nullcontext() if sync else ddp.no_sync()
