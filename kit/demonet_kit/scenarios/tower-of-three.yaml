# Beyond the paper: a tower of three in the centre.
name: tower-of-three
blocks: {red: L, green: C, yellow: R}
moves:
  - {move: red, onto: green}
  - {move: yellow, onto: red}
variation: {seed: 7, jitter: 0.04, light: 0.1}
