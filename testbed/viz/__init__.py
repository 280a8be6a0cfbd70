"""Seeing episodes: Rerun recordings (live and replayed from a run's tables) and top-down videos."""
