# Start set II with no-comm zones on 3% of the interior (reference layout).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
#
# Reference layout of the design notes (the paper's figures are lost): three
# 100 x 97 px boxes [x0, x1, y0, y1] on the agents' straight paths to the
# centre: 3 * 9700 / 966896 = 3.01%.
name: paper_set2_3pct
description: Start set II, three no-comm zones (3.01% of the interior), two obstacles.
extends: paper_defaults.yaml
robots:
  start:                            # set II (paper Figs. 7 and 8a), robots 1..6
    - [943, 319]
    - [1345, 128]
    - [1312, 536]
    - [500, 616]
    - [54, 437]
    - [194, 69]
communication:
  zones:
    - box: [340, 440, 346, 443]
    - box: [985, 1085, 192, 289]
    - box: [562, 662, 435, 532]
obstacles:
  - box: [860, 900, 270, 320]
  - box: [200, 240, 395, 440]
