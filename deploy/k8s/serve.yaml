# svodag-serve: serves /dags, builds from /scans; builds run in the pod, with
# --build-memory matching the memory it requests.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: svodag-serve
  labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: serve}
spec:
  replicas: 1  # one writer of the jobs database on the volume
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: serve}
  template:
    metadata:
      labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: serve}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 999, fsGroup: 999}
      containers:
        - name: serve
          image: svodag:latest
          args: ["--root", "/dags", "--inputs", "/scans", "--host", "0.0.0.0", "--port", "8080",
                 "--token-file", "/secrets/token", "--max-builds", "1", "--build-memory", "6G"]
          ports:
            - {name: http, containerPort: 8080}
          resources:
            requests: {cpu: "2", memory: 8Gi}
            limits: {memory: 8Gi}
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          securityContext: {allowPrivilegeEscalation: false, readOnlyRootFilesystem: true, capabilities: {drop: [ALL]}}
          volumeMounts:
            - {name: dags, mountPath: /dags}
            - {name: scans, mountPath: /scans, readOnly: true}
            - {name: token, mountPath: /secrets, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: dags
          persistentVolumeClaim: {claimName: svodag-dags}
        - name: scans
          persistentVolumeClaim: {claimName: svodag-scans, readOnly: true}
        - name: token
          secret: {secretName: svodag-token}
        - name: tmp
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: svodag-serve
  labels: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: serve}
spec:
  selector: {app.kubernetes.io/name: svodag, app.kubernetes.io/component: serve}
  ports:
    - {name: http, port: 80, targetPort: http}
