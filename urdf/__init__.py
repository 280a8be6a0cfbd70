"""Robot and object URDFs (package data)."""
