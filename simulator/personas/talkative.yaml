# The paper's persona: a talkative interviewee (SPEC section 5).
# Every parameter is documented in docs/simulator.md; shares are probabilities (0..1).
version: 1
name: talkative
description: >
  Talks at length, asks the interviewer questions, looks at the robot a lot and likes a lively
  robot: vivid gestures, body movements, a slightly fast speech rate, normal volume and pitch.
talkativeness: 0.85            # 0 (silent) .. 1 (talks without end); scales speech time
speech:
  mean_s: 30.0                 # mean answer length in seconds for talkativeness 1
  sigma: 0.35                  # log-normal spread of the answer length
  utterances: [2, 5]           # speech segments per answer (pauses between them)
  pause_s: [0.3, 1.2]          # pause between segments, seconds (shorter than silence_s)
  latency_s: [0.3, 1.5]        # delay before the user starts answering
  silence_s: 2.0               # silence that ends the round (SilenceDetected.duration)
question_rate: 0.06            # questions the user asks per second of speech
emotions:
  rate_hz: 1.0                 # emotion samples per second of the answer
  base: {angry: 0.03, disgust: 0.02, fear: 0.03, happy: 0.30, sad: 0.05, surprise: 0.10, neutral: 0.47}
  valence_gain: 1.6            # how strongly the user's mood (valence) shifts emotions
  carry_over: 0.35             # persistence of the mood's noise from round to round (AR(1))
gaze:
  rate_hz: 2.0                 # gaze samples per second of the answer
  contact: 0.60                # stationary share of eye contact with human-like robot gaze
  persistence: 0.75            # probability that an averted gaze stays on the same direction
  aversion: {down: 0.15, up: 0.05, left: 0.33, right: 0.33, diagonal: 0.14}
  stare_penalty: 0.20          # contact lost when the robot stares (people avert more)
  random_penalty: 0.08         # contact lost when the robot's gaze is random
  gaze_off_penalty: 0.10       # contact lost when the robot's gaze behaviour is off
  valence_gain: 0.25           # contact gained per unit of mood
preferences:                   # preferred expressive state and how much each attribute matters
  volume: {level: normal, strength: 1.0}
  speech_rate: {level: high, strength: 0.7}
  pitch: {level: normal, strength: 0.5}
  gesture: {level: vivid, strength: 1.0}
  movements: {level: "on", strength: 0.7}
  gaze: {level: "on", strength: 0.8}
reaction:
  comfort_gain: 2.5             # mood per unit of comfort with the robot's state (-1..1)
  mood_base: -0.4              # mood at zero comfort
  idle_penalty: 0.25           # mood lost when the robot changes nothing while the user is uncomfortable
noise:
  mood_sd: 0.20                # noise of the latent mood per round
  emotion_confusion: 0.10      # a perceived emotion sample is a random emotion
  gaze_confusion: 0.05         # a perceived gaze sample is a random direction
  face_lost_rate: 0.05         # probability that the face is lost once in a round
individuals:                   # how a sampled person deviates from the persona
  flips: [1, 2]                # number of preferences that change (min, max)
  strength_sd: 0.25            # relative spread of preference strengths
  talkativeness_sd: 0.08       # spread of talkativeness
