version: "1"
name: yaml_syntax
steps:
  - say: "Hello
  - ask: "How are you?"
