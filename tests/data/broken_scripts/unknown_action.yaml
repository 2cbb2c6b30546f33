version: "1"
name: unknown_action
steps:
  - say: "Hello"
  - do: wave_hand
    params: {arm: left}
  - decide:
    candidates: [louder, lauder]
