# One cell on one machine: a router and every stage as its own process (demonet launch deploy/cell.yaml).
cell: default
router: {listen: ["tcp/127.0.0.1:7447"]}
bus: {connect: ["tcp/127.0.0.1:7447"]}
model: ../models/cell
restart: {max: 10, window: 60, backoff: 0.5}
stages:
  - {stage: vision, impl: som}
  - {stage: motion, impl: dmp-ap}
  - {stage: learner, impl: paper}
  - {stage: planner, impl: dfs-tree}
