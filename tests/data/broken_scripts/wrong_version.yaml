version: "2"
name: wrong_version
steps:
  - say: "Hello"
