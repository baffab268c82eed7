"""Diplomacy: the engine-facing rules, board and text helpers, views and the PettingZoo adapter.

Importing this package loads nothing of the ``diplomacy`` extra; :mod:`.loader` does.
"""
