"""The contract: what every stage, plugin and client of a cell sees (the key-space, and later the hook specs,
protocols and messages). Nothing here imports the runtime."""
