# quadmesh Deployment: 2 workers per pod (= the CPU limit), probes on the service's own endpoints,
# read-only root filesystem, non-root, a grace period that covers the longest job deadline.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: quadmesh
  labels:
    app.kubernetes.io/name: quadmesh
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: quadmesh
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: quadmesh
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM drains (running jobs finish, queued ones get 503 + Retry-After, then exit 0):
      # preStop (5 s) + QUADMESH_MAX_DEADLINE_MS (120 s) + margin.
      terminationGracePeriodSeconds: 135
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: quadmesh
          image: quadmesh:latest
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          env:
            - name: QUADMESH_LISTEN
              value: "0.0.0.0:8080"
            - name: QUADMESH_WORKERS
              value: "2"
            - name: QUADMESH_QUEUE
              value: "8"
            - name: QUADMESH_QUEUE_TIMEOUT_MS
              value: "30000"
            - name: QUADMESH_DEADLINE_MS
              value: "60000"
            - name: QUADMESH_MAX_DEADLINE_MS
              value: "120000"
            - name: QUADMESH_LOG_FORMAT
              value: json
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            runAsNonRoot: true
            capabilities:
              drop: ["ALL"]
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 1
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          lifecycle:
            preStop:
              # let the endpoints controller take the pod out of the Service before the drain starts
              exec:
                command: ["sleep", "5"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 16Mi
