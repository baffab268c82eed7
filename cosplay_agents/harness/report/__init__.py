"""Reporting a run: tables, statistics, aggregates, plots and the skill-bank report."""
