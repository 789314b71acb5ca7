---
apiVersion: v1
kind: Service
metadata:
  name: s2h
  labels:
    app.kubernetes.io/name: s2h
spec:
  selector:
    app.kubernetes.io/name: s2h
  ports:
    - name: http
      port: 80
      targetPort: http
