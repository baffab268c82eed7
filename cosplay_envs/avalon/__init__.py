"""Avalon: pure rules, action parsing, text views, scenarios and the PettingZoo adapter."""
