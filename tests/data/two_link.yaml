# A planar two-link arm in the YAML robot format (metres, radians).
name: two_link
joints:
  - {name: shoulder, axis: [0, 0, 1], point: [0, 0, 0], lower: -1.5, upper: 1.5}
  - {name: elbow, axis: [0, 0, 1], point: [0.3, 0, 0], lower: -1.5, upper: 1.5}
marker: [0.55, 0, 0]
