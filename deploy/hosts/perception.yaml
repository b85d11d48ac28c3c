# The camera and vision host, beside the demonstrator: frames never leave it, observations do.
cell: default
bus: {mode: client, connect: ["tcp/ROUTER:7447"]}
model: /var/lib/demonet/perception
stages:
  - {stage: vision, impl: som}
  # a live camera source would go here, e.g. {stage: source, impl: webcam}; recordings are
  # played in with `demonet replay FILE.mcap --frames-only --connect tcp/ROUTER:7447`
