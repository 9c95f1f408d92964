# Fixed topology, no no-comm zones, no obstacles, start set I (paper Fig. 4).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
name: open_arena
description: Start set I in the open arena (fixed topology A1), step_max 500.
extends: paper_defaults.yaml
consensus:
  step_max: 500                     # the paper's value without switching
