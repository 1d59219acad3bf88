# Scale on CPU: meshing is CPU-bound and each pod runs as many workers as it has CPUs, so CPU use is the
# share of busy workers. 503s with Retry-After cover the seconds until new pods are ready.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: quadmesh
  labels:
    app.kubernetes.io/name: quadmesh
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: quadmesh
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
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 30
    scaleDown:
      # a scale-down drains pods for up to the grace period: go slowly
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
