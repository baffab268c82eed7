"""Pure rules modules: one per game, no Gymnasium import, randomness passed in."""
