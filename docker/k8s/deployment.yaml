# One oliviad: it is the single writer of the SQLite store on the PVC, so replicas
# stay at 1 and updates use Recreate (two pods must never open the store at once).
# See docker/README.md "Scaling" for stateless plan replicas.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: oliviad
  labels: {app.kubernetes.io/name: oliviad}
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels: {app.kubernetes.io/name: oliviad}
  template:
    metadata:
      labels: {app.kubernetes.io/name: oliviad}
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: oliviad
          image: olivia:dev
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - {name: http, containerPort: 8080, protocol: TCP}
          env:
            - {name: OLIVIA_LISTEN, value: "0.0.0.0:8080"}
            - {name: OLIVIA_DATA, value: /data}
            - {name: OLIVIA_TOKENS, value: /run/secrets/olivia_tokens}
            - {name: OLIVIA_DRAIN, value: "5"}
            - name: OLIVIA_TEACHER_URL
              value: ""            # e.g. https://vlm.example/v1/chat/completions
            - name: OLIVIA_TEACHER_API_KEY
              valueFrom:
                secretKeyRef: {name: olivia-teacher, key: api-key, optional: true}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          startupProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 2
            failureThreshold: 60
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 6Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: tokens, mountPath: /run/secrets, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: olivia-data}
        - name: tokens
          secret:
            secretName: olivia-tokens
            items:
              - {key: tokens, path: olivia_tokens}
        - name: tmp
          emptyDir: {}
