"""2048: pure rules (``rules``) and the Gymnasium adapter (``env``)."""
