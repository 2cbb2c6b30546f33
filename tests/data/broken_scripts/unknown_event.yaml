version: "1"
name: unknown_event
handlers:
  - name: on_question
    on: question_asked
    steps:
      - say: "Good question."
steps:
  - wait_for: silence
    timeout: 5
