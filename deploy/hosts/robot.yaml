# The robot host: the executor, here the hardware bridge's client (use dmcontrol for the simulator); it holds
# the cell's robot lease (one robot per cell). Mutual TLS: /etc/demonet/tls.json5 is deploy/tls/host-tls.json5
# with HOST=robot, ROUTER=the router's name.
cell: default
bus: {config: /etc/demonet/tls.json5}
model: /var/lib/demonet/robot
stages:
  - {stage: robot, impl: hardware, options: {cell: default}}
