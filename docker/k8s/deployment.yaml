---
# The s2h replicas. Every replica serves the whole API and runs jobs; they share PostgreSQL only.
# Secret s2h (not in this folder): database-url (postgresql://...), api-keys ("tenant:key,...").
apiVersion: apps/v1
kind: Deployment
metadata:
  name: s2h
  labels:
    app.kubernetes.io/name: s2h
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: s2h
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: s2h
    spec:
      terminationGracePeriodSeconds: 60  # SIGTERM: finish requests, hand running jobs back to the queue
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: s2h
          image: s2h:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
          env:
            - name: S2H_DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: s2h
                  key: database-url
            - name: S2H_API_KEYS
              valueFrom:
                secretKeyRef:
                  name: s2h
                  key: api-keys
            - name: S2H_WORKERS
              value: "2"
            - name: S2H_JOB_LEASE_S
              value: "30"
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 4Gi
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 60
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
            timeoutSeconds: 3
            failureThreshold: 2
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/s2h
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: data  # scratch only: with S2H_DATABASE_URL nothing durable is written here
          emptyDir: {}
        - name: tmp
          emptyDir: {}
