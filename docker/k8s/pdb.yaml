---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: s2h
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: s2h
