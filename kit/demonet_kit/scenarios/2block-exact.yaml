# Paper V-A-1: red on the left, blue on the right; red to the centre, then blue on top of red.
name: 2block-exact
blocks: {red: L, blue: R}
moves:
  - {move: red, to: C}
  - {move: blue, onto: red}
variation: {seed: 1, jitter: 0.06, light: 0.1, camera: 0.001}
