# Scale on CPU: every computation is CPU-bound, so CPU is the load.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tiptrack
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: tiptrack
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
