"""One base causal LM with the five named PEFT LoRA adapters of COS-PLAY.

The decision agent's ``skill_retrieval`` and ``action_taking`` and the skill-bank agent's
``segmentation``, ``contract`` and ``curator`` adapters share one frozen base model (the paper
splits LoRAs by function because one merged adapter interferes across objectives; Appendix
"Necessity of Using Different LoRA"). :meth:`AdapterModel.activate` makes exactly one adapter
trainable, so an update can never touch another adapter or the base; :meth:`reference` gives
the base policy (every adapter disabled), the KL reference of GRPO.

Saving is atomic: everything is written to a temporary sibling folder that is renamed into
place, so a crash never leaves a half-written adapter under the final name.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.core.atomic import atomic_directory
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.training.optim.models import load_base

__all__ = ["MANIFEST", "AdapterModel", "LoraSettings"]

#: File naming the adapters and their settings inside a saved adapter folder.
MANIFEST = "cosplay_adapters.json"


@dataclass(frozen=True)
class LoraSettings:
    """LoRA hyper-parameters shared by the five adapters (paper defaults: r 16, alpha 32).

    Attributes:
        r: rank of the low-rank update.
        alpha: scaling numerator (the update is scaled by ``alpha / r``).
        dropout: dropout on the LoRA input.
        target_modules: names of the linear layers that get adapters (Llama/Qwen naming).
        top_layers: adapt only the last ``top_layers`` decoder layers (0: every layer). The
            layers below then hold no trainable weight, so autograd keeps none of their
            activations and runs no backward pass through them: a training step costs about
            a forward pass plus the top layers' backward (``benchmarks/choice_sft_speed.py
            --top-layers`` measures it).
    """

    r: int = 16
    alpha: int = 32
    dropout: float = 0.05
    target_modules: tuple[str, ...] = (
        "q_proj",
        "k_proj",
        "v_proj",
        "o_proj",
        "gate_proj",
        "up_proj",
    )
    top_layers: int = 0

    def __post_init__(self) -> None:
        if self.top_layers < 0:
            raise ValueError(f"top_layers must be >= 0 (0: every layer), got {self.top_layers}")

    def peft_config(self, num_layers: int | None = None) -> Any:
        """The equivalent ``peft.LoraConfig`` for a model of ``num_layers`` decoder layers."""
        from peft import LoraConfig  # optional `local` extra (torch), loaded on use

        layers = None
        if self.top_layers:
            if num_layers is None:
                raise ValueError("top_layers needs the model's number of decoder layers")
            layers = list(range(max(0, num_layers - self.top_layers), num_layers))
        return LoraConfig(
            r=self.r,
            lora_alpha=self.alpha,
            lora_dropout=self.dropout,
            target_modules=list(self.target_modules),
            layers_to_transform=layers,
            task_type="CAUSAL_LM",
        )


class AdapterModel:
    """A base causal LM wrapped in a ``peft.PeftModel`` holding several named LoRA adapters.

    Args:
        model: a ``transformers`` causal LM (its weights are frozen).
        tokenizer: its tokenizer.
        names: adapter names (default: the five COS-PLAY adapters).
        settings: LoRA settings used for every adapter.
        seed: seeds each adapter's initialisation (LoRA's random ``A``), per adapter name, on
            a forked torch stream: the same seed gives the same adapters in any process and
            after any earlier use of torch, and the caller's global stream is left untouched.
    """

    def __init__(
        self,
        model: Any,
        tokenizer: Any,
        names: Sequence[str] = DEFAULT_ADAPTERS.names(),
        settings: LoraSettings = LoraSettings(),  # noqa: B008 (frozen)
        *,
        seed: int = 0,
        _peft: Any = None,
    ) -> None:
        if not names:
            raise ValueError("at least one adapter name is needed")
        if len(set(names)) != len(names):
            raise ValueError(f"adapter names must be unique, got {list(names)}")
        self.names: tuple[str, ...] = tuple(names)
        self.settings = settings
        self.tokenizer = tokenizer
        if _peft is None:
            import torch  # optional `local` extra (torch), loaded on use
            from peft import get_peft_model  # optional `local` extra (torch), loaded on use

            cfg = settings.peft_config(getattr(model.config, "num_hidden_layers", None))
            device = next(model.parameters()).device  # fork the GPU's stream too (fork_rng)
            with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
                torch.manual_seed(derive_seed(seed, "lora", self.names[0]))
                _peft = get_peft_model(model, cfg, adapter_name=self.names[0])
                for name in self.names[1:]:
                    torch.manual_seed(derive_seed(seed, "lora", name))
                    _peft.add_adapter(name, cfg)
        self.peft = _peft
        self._split_checked = False  # see split_lm
        self.active: str = self.names[0]
        self.activate(self.names[0])

    @classmethod
    def from_pretrained(
        cls,
        spec: str,
        names: Sequence[str] = DEFAULT_ADAPTERS.names(),
        settings: LoraSettings = LoraSettings(),  # noqa: B008
        dtype: str = "float32",
        *,
        device: str = "cpu",
        seed: int = 0,
    ) -> AdapterModel:
        """Load a base (a local folder, or ``"tiny"``; never downloads) and add fresh adapters.

        ``device`` is where the weights live (``"cuda"`` on a GPU); ``seed`` seeds the
        adapters' initialisation.
        """
        model, tokenizer = load_base(spec, dtype=dtype)
        return cls(model.to(device), tokenizer, names, settings, seed=seed)

    @property
    def device(self) -> Any:
        """The device the weights live on."""
        return next(self.peft.parameters()).device

    def fork_rng(self) -> Any:
        """``torch.random.fork_rng`` over the CPU stream and this model's GPU, if it has one.

        Training seeds torch inside it (dropout masks); ``torch.manual_seed`` also seeds every
        CUDA device, so forking only the CPU stream would reset a caller's GPU stream.
        """
        import torch  # optional `local` extra (torch), loaded on use

        device = self.device
        return torch.random.fork_rng(devices=[device] if device.type == "cuda" else [])

    def _check(self, name: str) -> None:
        if name not in self.names:
            raise KeyError(f"unknown adapter {name!r}; adapters: {', '.join(self.names)}")

    def activate(self, name: str) -> None:
        """Route the forward pass through ``name`` and make only its LoRA weights trainable."""
        self._check(name)
        self.peft.set_adapter(name)
        marker = f".{name}."
        for pname, param in self.peft.named_parameters():
            param.requires_grad_("lora_" in pname and marker in pname)
        self.active = name

    def parameters(self, name: str) -> dict[str, Any]:
        """Name -> tensor of adapter ``name``'s LoRA weights (live tensors, not copies)."""
        self._check(name)
        marker = f".{name}."
        return {n: p for n, p in self.peft.named_parameters() if "lora_" in n and marker in n}

    def trainable(self) -> list[Any]:
        """The parameters an optimiser may update now (the active adapter's only)."""
        return [p for p in self.peft.parameters() if p.requires_grad]

    def split_lm(self) -> tuple[Any, Any]:
        """The causal LM's decoder (LoRA layers inside it) and its LM head.

        Running them separately is what lets GRPO's log-probabilities and SFT's loss apply the
        head to the scored positions only (no ``[batch, width, vocab]`` tensor). That is the
        model's own computation only if its forward is exactly ``head(decoder(x))``: true of
        Llama, Qwen, Mistral and SmolLM, not of a model that post-processes its logits
        (Gemma-2's soft-capping, Cohere's logit scale). So the split is checked once against
        the model's own forward on a two-token probe, and a model that fails it is refused
        rather than trained on wrong log-probabilities.

        Raises:
            ValueError: the model's logits are not ``head(decoder(x))``.
        """
        import torch  # optional `local` extra (torch), loaded on use

        causal = self.peft.get_base_model()
        decoder, head = causal.get_decoder(), causal.get_output_embeddings()
        if not self._split_checked:
            probe = torch.tensor([[0, 1]], device=self.device)
            was_training = self.peft.training
            self.peft.eval()
            try:
                with torch.no_grad():
                    split = head(decoder(input_ids=probe, use_cache=False).last_hidden_state)
                    full = self.peft(input_ids=probe, use_cache=False).logits
            finally:
                self.peft.train(was_training)
            if not torch.allclose(split.float(), full.float(), rtol=1e-4, atol=1e-4):
                raise ValueError(
                    f"{type(causal).__name__}'s logits are not lm_head(decoder(x)) (its forward "
                    "post-processes them); completion-only log-probs and losses would be wrong"
                )
            self._split_checked = True
        return decoder, head

    @contextmanager
    def reference(self) -> Iterator[Any]:
        """Context in which the model is the base policy (all adapters disabled)."""
        with self.peft.disable_adapter():
            yield self.peft

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write every adapter (one subfolder each) and a manifest, atomically."""
        with atomic_directory(path) as tmp:
            for name in self.names:
                self.peft.save_pretrained(str(tmp), selected_adapters=[name])
            settings = asdict(self.settings) | {
                "target_modules": list(self.settings.target_modules)
            }
            manifest = {"names": list(self.names), "settings": settings}
            (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True))
        return Path(path)

    def load_weights(self, path: str | os.PathLike[str]) -> None:
        """Overwrite every adapter's weights with those saved at ``path`` (by :meth:`save`).

        The adapters must have the same names and settings (checked against the manifest);
        this is how a resumed run gets its exact weights back without rebuilding the model.
        """
        from peft.utils import (  # optional `local` extra (torch), loaded on use
            load_peft_weights,
            set_peft_model_state_dict,
        )

        folder = Path(path)
        manifest = json.loads((folder / MANIFEST).read_text())
        if list(manifest["names"]) != list(self.names):
            raise ValueError(f"saved adapters {manifest['names']} differ from {list(self.names)}")
        if manifest["settings"] != asdict(self.settings) | {
            "target_modules": list(self.settings.target_modules)
        }:
            raise ValueError(
                f"saved LoRA settings {manifest['settings']} differ from {self.settings}"
            )
        for name in self.names:
            weights = load_peft_weights(str(self._adapter_dir(folder, name)), device="cpu")
            set_peft_model_state_dict(self.peft, weights, adapter_name=name)
        self.activate(self.active)

    @classmethod
    def load(cls, model: Any, tokenizer: Any, path: str | os.PathLike[str]) -> AdapterModel:
        """Attach the adapters saved at ``path`` (by :meth:`save`) to a fresh base ``model``."""
        from peft import PeftModel  # optional `local` extra (torch), loaded on use

        folder = Path(path)
        manifest = json.loads((folder / MANIFEST).read_text())
        names = list(manifest["names"])
        raw = dict(manifest["settings"])
        settings = LoraSettings(**{**raw, "target_modules": tuple(raw["target_modules"])})
        peft = PeftModel.from_pretrained(
            model, str(cls._adapter_dir(folder, names[0])), adapter_name=names[0], is_trainable=True
        )
        for name in names[1:]:
            peft.load_adapter(
                str(cls._adapter_dir(folder, name)), adapter_name=name, is_trainable=True
            )
        return cls(model, tokenizer, names, settings, _peft=peft)

    @staticmethod
    def _adapter_dir(folder: Path, name: str) -> Path:
        """PEFT writes a non-default adapter to ``folder/name``."""
        sub = folder / name
        return sub if sub.is_dir() else folder
