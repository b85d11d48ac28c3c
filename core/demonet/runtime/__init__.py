"""The runtime: what runs the stages as threads and processes over the bus (the runners, one per stage)."""
