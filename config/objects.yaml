# The object catalog (ego_pose_ros/scene/catalog.py): written by `ego_pose object-catalog`
# from the /take/info of bags/samples/take_0000, bags/samples/take_0001, bags/samples/take_0002.
objects:
- back_height: 0.3955
  kind: chair
  marker_centre:
  - -0.1777
  - 0.0
  - 0.7032
  marker_id: 1
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.254
  movable: false
  name: chair
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.4657
    half:
    - 0.2187
    - 0.2419
    - 0.02
  - centre:
    - -0.1937
    - -0.2169
    - 0.2228
    half:
    - 0.025
    - 0.025
    - 0.2228
  - centre:
    - -0.1937
    - 0.2169
    - 0.2228
    half:
    - 0.025
    - 0.025
    - 0.2228
  - centre:
    - 0.1937
    - -0.2169
    - 0.2228
    half:
    - 0.025
    - 0.025
    - 0.2228
  - centre:
    - 0.1937
    - 0.2169
    - 0.2228
    half:
    - 0.025
    - 0.025
    - 0.2228
  - centre:
    - -0.1987
    - 0.0
    - 0.6834
    half:
    - 0.02
    - 0.2419
    - 0.1977
  seat_depth: 0.4374
  seat_height: 0.4857
  seat_width: 0.4838
- depth: 0.6486
  height: 1.0652
  kind: box
  marker_centre:
  - 0.3253
  - 0.0
  - 0.6391
  marker_id: 3
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.3
  movable: true
  name: box
  on_table: false
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.5326
    half:
    - 0.3243
    - 0.2556
    - 0.5326
  width: 0.5113
- height: 1.2952
  kind: obstacle
  marker_centre:
  - 0.2
  - 0.0
  - 1.0
  marker_id: 10
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.2785
  movable: false
  name: obstacle_0
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.6476
    half:
    - 0.199
    - 0.199
    - 0.6476
  side: 0.3979
- height: 0.8108
  kind: obstacle
  marker_centre:
  - 0.2128
  - 0.0
  - 0.6608
  marker_id: 11
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.2965
  movable: false
  name: obstacle_1
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.4054
    half:
    - 0.2118
    - 0.2118
    - 0.4054
  side: 0.4235
- height: 0.6282
  kind: obstacle
  marker_centre:
  - 0.1363
  - 0.0
  - 0.4782
  marker_id: 12
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.1894
  movable: false
  name: obstacle_2
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.3141
    half:
    - 0.1353
    - 0.1353
    - 0.3141
  side: 0.2706
- height: 0.9293
  kind: obstacle
  marker_centre:
  - 0.1447
  - 0.0
  - 0.7793
  marker_id: 13
  marker_normal:
  - 1.0
  - 0.0
  - 0.0
  marker_size: 0.2012
  movable: false
  name: obstacle_3
  parts:
  - centre:
    - 0.0
    - 0.0
    - 0.4646
    half:
    - 0.1437
    - 0.1437
    - 0.4646
  side: 0.2874
