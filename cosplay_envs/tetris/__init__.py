"""Tetris: pure rules, pieces, text views and the Gymnasium adapter."""
