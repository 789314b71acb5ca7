---
# CPU-bound work (ONNX, FK, GLB writing) runs in each pod's worker pool: scale on CPU.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: s2h
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: s2h
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
