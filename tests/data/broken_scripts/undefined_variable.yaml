version: "1"
name: undefined_variable
variables:
  name: "Alex"
  score: 0
steps:
  - say: "Hello {nmae}, welcome."
  - if: "scroe > 3 and perception.emotion.hapy > 0.2"
    then:
      - say: "{event.text}"
  - loop: [a, b]
    as: letter
    steps:
      - say: "{letter} {loop.idx}"
  - say: "{letter}"
