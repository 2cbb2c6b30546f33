version: "1"
name: bad_include
steps:
  - include: missing/file.yaml
  - include: cycle_a.yaml
