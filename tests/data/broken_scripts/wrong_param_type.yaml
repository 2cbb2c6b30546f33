version: "1"
name: wrong_param_type
steps:
  - do: wait
    params:
      seconds: "ten"
  - do: gaze_strategy
    params: {strategy: sideways}
  - wait: -1
  - do: gesture
    params: {name: wave, speed: 2}
