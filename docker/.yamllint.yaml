---
# yamllint for docker/ (make lint-deploy)
extends: default
rules:
  line-length:
    max: 110
  truthy:
    check-keys: false
  comments:
    min-spaces-from-content: 2
