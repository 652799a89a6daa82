# Step 3: check every tile, merge, write the DAG where svodag-serve serves it.
apiVersion: batch/v1
kind: Job
metadata:
  name: svodag-merge
  labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: merge}
spec:
  backoffLimit: 1
  template:
    metadata:
      labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: merge}
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: svodag:latest
          command: ["svodag", "merge", "--work", "/work/city", "-o", "/dags/city.svdag",
                    "--memory", "6G", "--threads", "4", "--force"]
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: work, mountPath: /work}
            - {name: dags, mountPath: /dags}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: svodag-work}
        - name: dags
          persistentVolumeClaim: {claimName: svodag-dags}
