# The hardware scenario with two no-comm zones.
# Units as in hardware_three_robots.yaml: px (1 px = 1 mm), kinematics per
# second, 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's
# broadcast.
#
# The paper's zones (the boxes of its Fig. 9) are lost with the figures; these
# two 300 x 300 mm boxes are ours. Each is centred on the straight path from a
# start position to the centroid of the three starts, (1083.3, 1950), half way
# along it: robot 1 (250, 250) -> centre (666.7, 1100); robot 3 (2800, 2800)
# -> centre (1941.7, 2375). They cover 2 * 90000 / 9000000 = 2% of the floor.
name: hardware_three_robots_zones
description: >-
  Paper section 7 with two no-comm zones of our own on the paths of robots 1
  and 3 to the centroid.
extends: hardware_three_robots.yaml
communication:
  zones:
    - box: [516.7, 816.7, 950, 1250]
    - box: [1791.7, 2091.7, 2225, 2525]
