# tiptrack as a stateless Deployment: any replica answers any request.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tiptrack
  labels:
    app.kubernetes.io/name: tiptrack
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: tiptrack
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: tiptrack
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # Longer than TIPTRACK_SHUTDOWN_GRACE, so that tiptrack's own shutdown (drain, cancel,
      # exit) ends before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 20
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: tiptrack
          image: tiptrack:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          env:
            - name: TIPTRACK_ADDR
              value: "0.0.0.0:8080"
            - name: TIPTRACK_LOG_FORMAT
              value: json
            # Slots per replica: one per core of the CPU limit below, twice over.
            - name: TIPTRACK_MAX_CONCURRENT
              value: "4"
            - name: TIPTRACK_TIME_LIMIT
              value: "20"
            - name: TIPTRACK_SHUTDOWN_GRACE
              value: "10"
            # Beyond loopback, require a token (a Secret named tiptrack with key token).
            - name: TIPTRACK_TOKEN
              valueFrom:
                secretKeyRef:
                  name: tiptrack
                  key: token
                  optional: true
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          # Liveness: the process answers. A busy replica is alive: never restart it for load.
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 2
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          # Readiness: a computation slot is free and nothing is wedged; taken out of the
          # Service's endpoints while every slot is busy and while shutting down.
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
            successThreshold: 1
