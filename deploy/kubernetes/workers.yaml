# Campaign workers as a Kubernetes Job: `parallelism` pods, each one `ascent worker` that
# joins the coordinator's router and ends (code 0) once it has had no case for 120 s, so
# the Job completes with the campaign. The image is deploy/container/Dockerfile's.
#
#   ascent campaign launch/campaigns/table4.toml --cases 1000 --no-local-workers \
#       --listen tcp/0.0.0.0:7447          # on a host the pods can reach
#   kubectl apply -f deploy/kubernetes/workers.yaml   # after setting ROUTER below
apiVersion: batch/v1
kind: Job
metadata:
  name: ascent-workers
spec:
  parallelism: 16
  completions: 16
  backoffLimit: 4
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: worker
          image: ascent:latest
          env:
            - name: ROUTER
              value: tcp/coordinator.example:7447
            # The pod's name is unique: it is the worker's name on the bus.
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          args: ["worker", "--connect", "$(ROUTER)", "--name", "$(POD_NAME)",
                 "--work-dir", "/tmp/work", "--idle-exit-s", "120"]
          resources:
            requests: { cpu: "1", memory: 1Gi }
            limits: { memory: 2Gi }
