# Paper V-A-3, second video: green left, red right; green to the centre, tapped, then red on top.
name: 2block-tap
blocks: {green: L, red: R}
moves:
  - {move: green, to: C}
  - {tap: green}
  - {move: red, onto: green}
variation: {seed: 2, jitter: 0.06, light: 0.15, camera: 0.001}
