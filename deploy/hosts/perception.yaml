# The camera and vision host, beside the demonstrator: frames never leave it, observations do.
# Mutual TLS: /etc/demonet/tls.json5 is deploy/tls/host-tls.json5 with HOST=perception, ROUTER=the router's name.
cell: default
bus: {config: /etc/demonet/tls.json5}
model: /var/lib/demonet/perception
stages:
  - {stage: vision, impl: som}
  # a live camera source would go here, e.g. {stage: source, impl: webcam}; recordings are
  # played in with `demonet replay FILE.mcap --frames-only --config /etc/demonet/tls.json5`
