# Shared storage: the work directory every tile pod reads and writes
# (ReadWriteMany: NFS, CephFS, ...), and the DAGs that svodag-serve serves.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: svodag-work
  labels: {app.kubernetes.io/name: svodag}
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 200Gi
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: svodag-dags
  labels: {app.kubernetes.io/name: svodag}
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 100Gi
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: svodag-scans
  labels: {app.kubernetes.io/name: svodag}
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests:
      storage: 500Gi
