"""What a run writes: output folders, atomic files, metrics.json, trajectory.csv and figures."""
