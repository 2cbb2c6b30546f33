# The 12-question fake job interview of the paper (SPEC section 9): a greeting question
# (round 0), then for each of the 12 questions a decision point (the adaptive decision module
# picks one of the 14 adaptive actions) followed by the question (rounds 1..12), then closing.
version: "1"
name: job_interview
description: >
  Fake job interview with 12 questions. Before each question the decision module chooses an
  adaptive action (louder, slower, gesture style, ...) from the user's reaction to the last one.
metadata:
  author: adaptive-hri
  language: en
  paper: "Applied Sciences 2024, 14(24), 11805"

variables:
  company: "Nordwind Robotics"
  candidate: "there"
  questions:
    - "Could you start by telling me a little about yourself and your background?"
    - "What made you apply for the position of junior software engineer with us?"
    - "What do you know about our company and what we build?"
    - "Which of your past projects are you most proud of, and why?"
    - "Tell me about a time you had to solve a difficult problem under time pressure."
    - "How do you usually handle disagreements with colleagues?"
    - "What would you say are your greatest strengths?"
    - "And what is one weakness you are actively working on?"
    - "Describe a situation where you had to learn something new very quickly."
    - "How do you keep yourself organised when you work on several tasks at once?"
    - "Where do you see yourself professionally in five years?"
    - "Finally, why should we choose you for this role?"

handlers:
  # The user asks the robot a question during an answer: once the answer is over (the next
  # step boundary), the robot replies, then the interview resumes where it was.
  - name: answer_user_question
    on: question_detected
    mode: interrupt
    steps:
      - say: >-
          That is a good question. The role is part of a small team building software for
          service robots at {company}, and you will hear more details at the end of the
          interview. Let us continue.

steps:
  - say: "Hello {candidate}, and welcome to {company}. I am Pepper, and I will conduct your interview today."
  - ask: "Before we begin, how are you feeling today?"        # round 0
    timeout: 90
  - say: "Thank you. I will now ask you twelve questions. Take your time with each answer."
  - loop: questions
    as: question
    steps:
      - decide:                                               # one decision before each question
      - ask: "{question}"                                     # rounds 1..12
        timeout: 90
        on_timeout:
          - say: "Let us move on to the next question."
  - say: >-
      Thank you very much for your time and your answers. We will get back to you within
      a week. Goodbye!
  - do: gesture
    params: {name: bow}
