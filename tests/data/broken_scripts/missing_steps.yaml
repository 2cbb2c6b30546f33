version: "1"
name: missing_steps
description: the top-level steps are missing
