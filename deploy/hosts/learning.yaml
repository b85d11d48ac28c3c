# The learning and planning host: it runs the cell's router too.
cell: default
router: {listen: ["tcp/0.0.0.0:7447"]}
bus: {connect: ["tcp/127.0.0.1:7447"]}
model: /var/lib/demonet/learning
restart: {max: 10, window: 60, backoff: 0.5}
stages:
  - {stage: motion, impl: dmp-ap}
  - {stage: learner, impl: paper}
  - {stage: planner, impl: dfs-tree}
