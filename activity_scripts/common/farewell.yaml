# Shared closing used by several scenarios through `- include: common/farewell.yaml`.
# An included file contributes its steps (run where the include step stands) and its
# sub-activities, handlers and variable defaults to the including script.
version: "1"
name: farewell
description: Thank the visitor and say goodbye, with a wave.

variables:
  visitor: "friend"

activities:
  wave_goodbye:
    description: Wave and say a short goodbye line.
    params:
      line: "Goodbye!"
    steps:
      - do: gesture
        params: {name: wave}
      - say: "{line}"

steps:
  - say: "Thank you for spending time with me, {visitor}."
  - run: wave_goodbye
    with:
      line: "Goodbye, and have a wonderful day!"
