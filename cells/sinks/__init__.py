"""Sinks: cells that write what flows into them to the run's output folder."""
