# The robot host: the executor, here the hardware bridge's client (use dmcontrol for the simulator).
cell: default
bus: {mode: client, connect: ["tcp/ROUTER:7447"]}
model: /var/lib/demonet/robot
stages:
  - {stage: robot, impl: hardware, options: {cell: default, connect: "tcp/ROUTER:7447"}}
