version: "1"
name: missing_field
steps:
  - do: gesture
    params: {}
  - if: "round > 2"
  - loop: [1, 2, 3]
