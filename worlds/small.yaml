# A quick 12 m x 8 m world for tests and demos: one shelf row, two pillars, three targets.
world:
  name: small
  size: [12.0, 8.0]
  wall_height: 2.0
  depot: [0.5, 0.5, 2.5, 2.5]
  shelves: {rows: 1, x0: 4.5, x1: 10.5, y0: 4.8, spacing: 3.0, depth: 0.8, height: 1.5,
            segment: 2.5, gap: 1.5, jitter: 0.2}
  pillars: 2
  pallets: 0
  targets: {count: 3, labels: [red, green, blue], size: 0.25, clearance: 0.6}
rates: {physics_hz: 120, control_hz: 10, step_s: 1.0}
run: {robots: 2, max_steps: 400}
