# Paper V-B-2: the same task with blue moved before red.
name: 3block-other
blocks: {blue: L, green: R, red: {on: green}}
moves:
  - {move: blue, to: CL}
  - {move: red, to: CR}
  - {move: green, onto: [blue, red]}
variation: {seed: 5, jitter: 0.05, light: 0.1, camera: 0.001}
