version: "1"
name: recursion
activities:
  ping:
    - run: pong
  pong:
    - run: ping
  greet:
    params: [who]
    steps:
      - say: "Hello {who}"
handlers:
  - name: side
    on: face_found
    mode: parallel
    steps:
      - ask: "Who are you?"
steps:
  - run: ping
  - run: greet
  - run: greet
    with: {who: "you", whom: "me"}
  - run: grete
  - set: {round: 3}
