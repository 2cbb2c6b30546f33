# An anxious interviewee: medium talkativeness, fearful and easily unsettled, sensitive to
# loudness and staring, prefers a slow, quiet, steady robot that still looks at them.
version: 1
name: anxious
description: >
  Talks in bursts with long pauses, shows fear and surprise, loses eye contact under a stare,
  and reacts strongly to a loud, fast or high-pitched robot; prefers low volume, slow speech,
  low pitch, normal gestures, no body movements, robot gaze on.
talkativeness: 0.6
speech:
  mean_s: 25.0
  sigma: 0.45
  utterances: [2, 6]
  pause_s: [0.5, 1.6]
  latency_s: [0.6, 2.0]
  silence_s: 2.2
question_rate: 0.04
emotions:
  rate_hz: 1.0
  base: {angry: 0.03, disgust: 0.02, fear: 0.16, happy: 0.16, sad: 0.08, surprise: 0.12, neutral: 0.43}
  valence_gain: 1.5
  carry_over: 0.5
gaze:
  rate_hz: 2.0
  contact: 0.50
  persistence: 0.70
  aversion: {down: 0.30, up: 0.10, left: 0.25, right: 0.25, diagonal: 0.10}
  stare_penalty: 0.30
  random_penalty: 0.12
  gaze_off_penalty: 0.10
  valence_gain: 0.25
preferences:
  volume: {level: low, strength: 1.0}
  speech_rate: {level: low, strength: 0.9}
  pitch: {level: low, strength: 0.6}
  gesture: {level: normal, strength: 0.5}
  movements: {level: "off", strength: 0.6}
  gaze: {level: "on", strength: 0.6}
reaction:
  comfort_gain: 2.2
  mood_base: -0.2
  idle_penalty: 0.3
noise:
  mood_sd: 0.2
  emotion_confusion: 0.12
  gaze_confusion: 0.06
  face_lost_rate: 0.10
individuals:
  flips: [1, 2]
  strength_sd: 0.3
  talkativeness_sd: 0.1
