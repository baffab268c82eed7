"""Collecting experience: rollouts, the chat backends over the training model, cold-start data."""
