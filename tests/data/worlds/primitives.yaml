# Hand-written primitive world for tests/test_world.py (numbers are derived there).
# Extra top-level keys, as a scenario file would have them, must be ignored by load_world.
name: primitives test world
start: [0.0, 0.0]
goal: [5.0, 0.0]
obstacles:
  - {type: cylinder, center: [0.0, 2.5], radius: 0.5}
  - {type: wall, start: [-3, 4], end: [3, 4], thickness: 0.2}
  - {type: box, center: [1, 1], size: [0.5, 2.0], yaw: 0.0}
  - {type: polygon, vertices: [[0, -3], [1, -3], [0, -2]]}
  # A diamond: a sqrt(2) x sqrt(2) box turned by 45 degrees has its corners at distance 1
  # from its centre on the axes.
  - {type: box, center: [-4, 0], size: [1.4142135623730951, 1.4142135623730951], yaw_deg: 45}
  # Only seen between 0 and 1 m height.
  - {type: circle, center: [4, 0], radius: 0.3, height: [0.0, 1.0], name: low post}
  # Non-convex (L-shaped) polygon, clockwise on purpose, closing vertex repeated.
  - type: polygon
    vertices: [[6, 0], [6, 2], [7, 2], [7, 1], [8, 1], [8, 0], [6, 0]]
