"""The optimisers: GRPO (step, batch, config), SFT, LoRA adapters, base models, DDP, checkpoints."""
