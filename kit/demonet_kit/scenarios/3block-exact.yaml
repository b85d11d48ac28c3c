# Paper V-B-1: blue left, red on green at the right; red to the centre, blue beside it, green on both.
name: 3block-exact
blocks: {blue: L, green: R, red: {on: green}}
moves:
  - {move: red, to: CR}
  - {move: blue, to: CL}
  - {move: green, onto: [blue, red]}
variation: {seed: 4, jitter: 0.05, light: 0.1, camera: 0.001}
