sequence:
  tum_max_dt: 0.03
  sevenscenes_rgb: drop
  intrinsics: "525 525 319.5 239.5"
outer:
  count: 4
  ratio: 1e-3
  inner:
    enabled: true
    name: abc
