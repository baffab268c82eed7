"""The optimisers: GRPO (step, batch, config), SFT, the LoRA adapters, base models, DDP, checkpoints."""
