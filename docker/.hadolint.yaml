---
# hadolint (make lint-deploy). DL3008: Debian's assimp-utils and gcc come from the base image's release.
ignored:
  - DL3008
failure-threshold: info
