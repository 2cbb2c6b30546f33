version: "1"
name: cycle_a
steps:
  - include: cycle_b.yaml
