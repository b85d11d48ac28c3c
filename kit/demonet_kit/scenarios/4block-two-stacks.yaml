# Beyond the paper: four blocks into two stacks of two.
name: 4block-two-stacks
blocks: {red: LL, yellow: LC, blue: RC, green: RR}
moves:
  - {move: yellow, onto: red}
  - {move: green, onto: blue}
variation: {seed: 6, jitter: 0.05, light: 0.1}
