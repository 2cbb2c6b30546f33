version: "1"
name: duplicate_names
handlers:
  - name: react
    on: face_lost
    steps:
      - say: "Where did you go?"
  - name: react
    on: face_found
    steps:
      - say: "There you are."
activities:
  greet:
    - say: "Hello"
  greet:
    - say: "Hi"
steps:
  - run: greet
