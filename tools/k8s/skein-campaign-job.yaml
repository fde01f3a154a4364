apiVersion: batch/v1
kind: Job
metadata:
  name: skein-ten-forest
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: skein
          image: registry.example/skein:0.1.0   # an image with the skein binary and scenarios/
          command: ["sh", "-c"]
          args:
            - >-
              skein sweep scenarios/ten-forest.toml --seeds 10000
              --shard "${JOB_COMPLETION_INDEX}/16" --quiet
              --out "/results/shards/${JOB_COMPLETION_INDEX}"
          env:
            - name: RAYON_NUM_THREADS
              value: "4"
          resources:
            requests: { cpu: "4", memory: "1Gi" }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: skein-results }
