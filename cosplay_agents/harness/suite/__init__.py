"""What a benchmark runs: the suite presets, their schema, entries and command-line overrides."""
