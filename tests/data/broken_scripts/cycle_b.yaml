version: "1"
name: cycle_b
steps:
  - say: "in b"
  - include: cycle_a.yaml
