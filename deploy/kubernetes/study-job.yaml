# A robustness study fanned out over 8 pods: pod i computes shard i of 8 of the study in the
# ConfigMap `tiptrack-study` (key request.json) and prints the response; merge the shards'
# `study.statistics` with POST /v1/feedforward/robustness/merge (see docs/operations.md).
# Not applied with the service (kustomization.yaml leaves it out): `kubectl apply -f` it per study.
apiVersion: batch/v1
kind: Job
metadata:
  name: tiptrack-study
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: shard
          image: tiptrack:0.1.0
          command: ["tiptrack"]
          args: ["run", "feedforward/robustness", "/study/request.json", "--shard", "$(SHARD)/8"]
          env:
            - name: SHARD
              valueFrom:
                fieldRef:
                  fieldPath: metadata.annotations['batch.kubernetes.io/job-completion-index']
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: study
              mountPath: /study
              readOnly: true
      volumes:
        - name: study
          configMap:
            name: tiptrack-study
