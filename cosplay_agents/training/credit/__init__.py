"""Credit assignment: the adapters' rewards and every GRPO group builder."""
