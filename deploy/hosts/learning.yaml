# The learning and planning host: it runs the cell's router too. Mutual TLS with the router's access control
# (docs/deploy.md, section 6): router-tls.json5 from deploy/tls/ (CERTS: this host's router folder), and this
# host's own stages connect to it as the identity "learning" (host-tls.json5 with HOST=learning,
# ROUTER=localhost: a name the router's certificate carries).
cell: default
router: {config: /etc/demonet/router-tls.json5}
bus: {config: /etc/demonet/tls.json5}
model: /var/lib/demonet/learning
restart: {max: 10, window: 60, backoff: 0.5}
stages:
  - {stage: motion, impl: dmp-ap}
  - {stage: learner, impl: paper}
  - {stage: planner, impl: dfs-tree}
