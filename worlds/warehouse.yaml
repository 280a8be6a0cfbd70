# A 30 m x 20 m warehouse: four shelf rows with cross-aisles, pillars, pallets,
# twelve targets of three colours, one depot in the lower-left corner.
# Everything below the layout (rates, channel, ...) is an ordinary config section.
world:
  name: warehouse
  size: [30.0, 20.0]
  wall_height: 2.5
  depot: [0.5, 0.5, 3.5, 3.5]
  shelves: {rows: 4, x0: 7.0, x1: 28.0, y0: 5.0, spacing: 3.6, depth: 0.9, height: 2.0,
            segment: 6.0, gap: 2.0, jitter: 0.3}
  pillars: 6
  pallets: 5
  targets: {count: 12, labels: [red, green, blue], size: 0.25, clearance: 0.6}
rates: {physics_hz: 120, control_hz: 10, step_s: 1.0}
run: {robots: 4, max_steps: 1500}
