"""Recording labelled reaches with the real band: the guided session, its folder, motion capture,
clock alignment, and the dataset built from them (docs/recording.md)."""
