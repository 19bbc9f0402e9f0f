"""Object models for recognition: sampled surfaces, a SQLite model database, the CLI."""
