# A short quiz: questions with expected answers (checked against what speech recognition heard), a score kept in a variable, waits with
# timeouts, a while loop for a bonus round, decisions limited to a few adaptive actions, and
# sub-activities with parameters.
version: "1"
name: quiz
description: A five-question general-knowledge quiz that adapts the robot's voice to the player.
metadata:
  author: adaptive-hri
  language: en

variables:
  player: "player"
  score: 0
  bonus_rounds: 0
  quiz:
    - {q: "What is the capital of France?", a: "Paris"}
    - {q: "How many legs does a spider have?", a: "eight"}
    - {q: "Which planet is known as the red planet?", a: "Mars"}
    - {q: "What is the boiling point of water in degrees Celsius?", a: "one hundred"}
    - {q: "Who painted the Mona Lisa?", a: "Leonardo da Vinci"}

handlers:
  - name: hint_request
    on: question_detected
    when: "contains(lower(event.text), 'hint')"
    steps:
      - say: "No hints in this quiz, sorry! But you are doing well."

activities:
  reveal:
    params: {answer: "", number: 0}
    steps:
      - say: "The answer to question {number} was: {answer}."
  cheer:
    - do: gesture
      params: {name: applause}
    - say: "Well done!"

steps:
  - say: "Hello {player}! Let us play a quiz with {len(quiz)} questions."
  - wait: 1
  - loop: quiz
    as: item
    steps:
      - decide:
        candidates: [nothing, louder, quieter, slower, faster]
        store: last_adaptation
      - ask: "Question {loop.index} of {loop.length}: {item.q}"
        timeout: 20
        on_timeout:
          - say: "Time is up!"
      - if: "not last_round.timed_out and contains(lower(last_round.answer), lower(item.a))"
        then:
          - set:
              score: {expr: "score + 1"}
          - if: "loop.last or score % 2 == 0"
            then:
              - run: cheer
        else:
          - run: reveal
            with: {answer: "{item.a}", number: "{loop.index}"}
  - say: "You answered {score} of {len(quiz)} questions."
  - while: "score >= 3 and bonus_rounds < 2"
    max_iterations: 5
    steps:
      - set:
          bonus_rounds: {expr: "bonus_rounds + 1"}
      - ask: "Bonus question {bonus_rounds}: can you name a famous robot?"
        timeout: 15
  - wait_for: silence_detected
    timeout: 3
  - if: "score == len(quiz)"
    then:
      - say: "A perfect score! Congratulations!"
    else:
      - say: "Thank you for playing, {player}!"
