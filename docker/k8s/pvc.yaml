# The SQLite store, image blobs and model versions. ReadWriteOnce: one writer.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: olivia-data
  labels: {app.kubernetes.io/name: oliviad}
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 20Gi
