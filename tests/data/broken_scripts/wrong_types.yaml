version: "1"
name: wrong_types
steps:
  - ask: "How are you?"
    timeout: "ten"
    timout: 5
  - sya: "Hello"
  - say: "Hi"
    ask: "Both?"
  - set: [a, b]
  - if: "round >"
    then: []
  - repeat: 2
    steps: "say hello"
  - say: "Hello {"
