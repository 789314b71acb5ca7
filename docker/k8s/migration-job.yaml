---
# Apply the schema migrations before rolling out a new version (kubectl apply -f migration-job.yaml, wait
# for completion). Replicas also migrate at start-up under the same advisory lock, so this is a no-op then.
apiVersion: batch/v1
kind: Job
metadata:
  name: s2h-migrate
spec:
  backoffLimit: 3
  ttlSecondsAfterFinished: 3600
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: migrate
          image: s2h:0.1.0
          command: ["python", "-m", "service.store.pg_migrate"]
          env:
            - name: S2H_DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: s2h
                  key: database-url
          resources:
            requests:
              cpu: 100m
              memory: 128Mi
            limits:
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
