# Paper V-A-4: the start and goal pictures of minor generalisation (green left, blue right).
name: 2block-greenblue
blocks: {green: L, blue: R}
moves:
  - {move: green, to: C}
  - {move: blue, onto: green}
variation: {seed: 3, jitter: 0.06, light: 0.1, camera: 0.001}
