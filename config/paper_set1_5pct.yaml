# Start set I with no-comm zones on 5% of the interior (reference layout).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
#
# Reference layout of the design notes (the paper's figures are lost): four
# 110 x 110 px boxes [x0, x1, y0, y1] on the agents' straight paths to the
# centre: 4 * 12100 / 966896 = 5.01%.
name: paper_set1_5pct
description: Start set I, four no-comm zones (5.01% of the interior), two obstacles.
extends: paper_defaults.yaml
communication:
  zones:
    - box: [895, 1005, 450, 560]
    - box: [300, 410, 440, 550]
    - box: [790, 900, 170, 280]
    - box: [280, 390, 230, 340]
obstacles:
  - box: [780, 830, 400, 470]
  - box: [235, 275, 530, 590]
