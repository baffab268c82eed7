"""Candy Crush: pure rules, action ids, text views and the Gymnasium adapter."""
