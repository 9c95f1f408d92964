# Fixed topology, no no-comm zones, no obstacles, start set II.
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
name: open_arena_set2
description: Start set II in the open arena (fixed topology A1), step_max 500.
extends: open_arena.yaml
robots:
  start:                            # set II (paper Figs. 7 and 8a), robots 1..6
    - [943, 319]
    - [1345, 128]
    - [1312, 536]
    - [500, 616]
    - [54, 437]
    - [194, 69]
