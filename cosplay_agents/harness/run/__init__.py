"""Running a suite: the runner, episode play, records, executors and progress."""
