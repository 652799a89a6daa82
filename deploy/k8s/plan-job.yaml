# Step 1: scan and partition into the shared work directory.
apiVersion: batch/v1
kind: Job
metadata:
  name: svodag-plan
  labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: plan}
spec:
  backoffLimit: 2
  template:
    metadata:
      labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: plan}
    spec:
      restartPolicy: Never
      containers:
        - name: plan
          image: svodag:latest
          command: ["svodag", "plan", "/scans/city.ply", "--work", "/work/city", "--voxel-size", "0.05",
                    "--memory", "6G", "--threads", "4", "--progress", "json"]
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: work, mountPath: /work}
            - {name: scans, mountPath: /scans, readOnly: true}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: svodag-work}
        - name: scans
          persistentVolumeClaim: {claimName: svodag-scans, readOnly: true}
