apiVersion: v1
kind: Service
metadata:
  name: oliviad
  labels: {app.kubernetes.io/name: oliviad}
spec:
  selector: {app.kubernetes.io/name: oliviad}
  ports:
    - {name: http, port: 8080, targetPort: http, protocol: TCP}
