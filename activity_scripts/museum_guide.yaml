# A museum guide greeting a visitor: waits for a face (with a timeout), presents exhibits in a
# loop, answers the visitor's questions (interrupting handler), reacts to the visitor looking
# away (parallel handler), adapts with decision points, and reuses a shared farewell.
version: "1"
name: museum_guide
description: Pepper welcomes a visitor and presents three exhibits, answering questions on the way.
metadata:
  author: adaptive-hri
  language: en

variables:
  museum: "City Museum of Technology"
  visitor: "visitor"
  exhibits:
    - {title: "the steam engine", room: "hall A", fact: "It powered the first textile mills of the region."}
    - {title: "the first computer of the city", room: "hall B", fact: "It filled a whole room and had 4 kilobytes of memory."}
    - {title: "the robot workshop", room: "the basement", fact: "You can program a small robot there yourself."}
  questions_answered: 0

handlers:
  - name: visitor_question
    on: question_detected
    mode: interrupt            # runs at the next step boundary, then the tour resumes
    steps:
      - set:
          questions_answered: {expr: "questions_answered + 1"}
      - if: "event.text != ''"          # speech recognition may not have caught the words
        then:
          - say: "You asked: {event.text}"
      - say: "That is a great question; our staff at the desk can tell you much more."
  - name: visitor_looks_away
    on: gaze_sample
    mode: parallel             # alongside the main flow: a quick gesture, no speech
    when: "event.direction != 'contact' and perception.gaze.contact < 0.3"
    steps:
      - do: gesture
        params: {name: point_forward}
  - name: visitor_left
    on: face_lost
    once: true
    steps:
      - log: "the visitor's face was lost during round {round}"
        level: warning

activities:
  present_exhibit:
    params: [exhibit]
    steps:
      - say: "Let me tell you about {exhibit.title}, which you can find in {exhibit.room}."
      - do: gesture
        params: {name: explain}
      - say: "{exhibit.fact}"

steps:
  - do: gaze_strategy
    params: {strategy: human}
  - wait_for: face_found
    timeout: 30
    store: face
    on_timeout:
      - log: "no face seen within 30 s; greeting anyway"
  - say: "Welcome to the {museum}! I am Pepper, your guide today."
  - ask: "Is this your first visit here?"
    timeout: 90
  - loop: exhibits
    as: exhibit
    steps:
      - run: present_exhibit
        with:
          exhibit: "{exhibit}"
      - decide:
      - ask: "Would you like to hear more about {exhibit.title}?"
        timeout: 90
        on_timeout:
          - say: "No problem, let us move on."
      - if: "perception.emotion.happy > 0.3 or perception.gaze.contact > 0.6"
        then:
          - say: "I am glad you enjoy it!"
        else:
          - do: gesture
            params: {name: nod}
  - if: "questions_answered > 0"
    then:
      - say: "Thank you for your {questions_answered} questions today."
  - include: common/farewell.yaml
