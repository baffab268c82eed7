"""Evaluating a trained run: the paper's ablation rows and the retention check."""
