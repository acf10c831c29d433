# A render in 8 parts as a Kubernetes Indexed Job: pod K renders part K/8 into the shared
# volume (JOB_COMPLETION_INDEX is K); a merge follows once the Job completes:
#   kubectl apply -f scripts/k8s-parts.yaml
#   kubectl wait --for=condition=complete job/rayflow-parts
#   rayflow merge /shared/parts/part_*.exr -o /shared/conference.exr
# The image must hold the rayflow binary and the scene; /shared is a ReadWriteMany volume.
# docs/parts.md: not run on a cluster here.
apiVersion: batch/v1
kind: Job
metadata:
  name: rayflow-parts
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: render
          image: rayflow:latest
          command: ["sh", "-c"]
          args:
            - >-
              rayflow render /scenes/conference --backend auto --spp 1024 --quiet
              --exr /shared/parts/part_${JOB_COMPLETION_INDEX}.exr
              --part ${JOB_COMPLETION_INDEX}/8
          volumeMounts:
            - { name: shared, mountPath: /shared }
      volumes:
        - name: shared
          persistentVolumeClaim: { claimName: rayflow-shared }
