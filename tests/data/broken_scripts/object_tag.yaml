version: "1"
name: object_tag
steps:
  - say: !!python/object/apply:os.system ["echo owned"]
