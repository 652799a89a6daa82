# Step 2: the tiles, as an Indexed Job: completion index I builds shard I/N.
# N is `completions` and must match the N after --shard (here 16). A failed
# index is retried by Kubernetes (backoffLimitPerIndex); a shard is safe to
# run twice.
apiVersion: batch/v1
kind: Job
metadata:
  name: svodag-tiles
  labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: tiles}
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    metadata:
      labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: tiles}
    spec:
      restartPolicy: Never
      containers:
        - name: tile
          image: svodag:latest
          command: ["/bin/sh", "-c",
                    "exec svodag tile --work /work/city --shard ${JOB_COMPLETION_INDEX}/16 --memory 6G --threads 4"]
          # --memory is 3/4 of the limit: the build keeps its own bound.
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: work, mountPath: /work}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: svodag-work}
